"""The ctypes mirror of the shader's uniform block matches the GLSL struct."""

import ctypes
import re
from pathlib import Path

import numpy as np
import pytest

from volray.addon.core.camera import ndc_ray_basis, unproject
from volray.addon.core.clipping import MAX_CLIP_PLANES
from volray.addon.render.params import MarchSettings, VolrayParams, pack_params

GLSL = Path(__file__).resolve().parents[2] / "gpu_shaders" / "volray_params.glsl"
STD140_SIZES = {"vec4": 16, "mat4": 64}


def glsl_members():
    body = re.search(r"struct VolrayParams\s*{(.*?)};", GLSL.read_text(), re.DOTALL).group(1)
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.DOTALL)
    return re.findall(r"(vec4|mat4)\s+(\w+)(?:\[(\d+)\])?\s*;", body)


def test_struct_matches_glsl_members_and_size():
    members = glsl_members()
    assert [name for _t, name, _n in members] == [name for name, _c in VolrayParams._fields_]
    assert ctypes.sizeof(VolrayParams) == sum(STD140_SIZES[t] * int(n or 1) for t, _name, n in members)
    assert dict((name, int(n)) for _t, name, n in members if n) == {"clip_planes": MAX_CLIP_PLANES, "channel_maps": 4}
    assert ctypes.sizeof(VolrayParams) % 16 == 0


def perspective():
    from volray.addon.core.camera import look_at, perspective_matrix

    return look_at((3.0, -4.0, 2.0), (0.5, 0.5, 0.5)), perspective_matrix(0.8, 1.5, 0.1, 100.0)


def test_ray_basis_is_affine_in_ndc():
    view, proj = perspective()
    basis = ndc_ray_basis(view, proj)
    inv = np.linalg.inv(proj @ view)
    for x, y in [(-1.0, -1.0), (0.3, -0.7), (1.0, 1.0)]:
        near = basis.near[0] + x * basis.near[1] + y * basis.near[2]
        far_minus_near = basis.direction[0] + x * basis.direction[1] + y * basis.direction[2]
        np.testing.assert_allclose(near, unproject(inv, (x, y, -1.0)), atol=1e-9)
        np.testing.assert_allclose(far_minus_near, unproject(inv, (x, y, 1.0)) - near, rtol=1e-9, atol=1e-7)


def test_ray_basis_matches_reference_pixel_rays():
    from volray.addon.core.camera import pixel_rays

    view, proj = perspective()
    width, height = 7, 5
    origins, dirs = pixel_rays(view, proj, width, height)
    basis = ndc_ray_basis(view, proj)
    row, col = 3, 5
    x, y = (col + 0.5) / width * 2 - 1, (row + 0.5) / height * 2 - 1
    d = basis.direction[0] + x * basis.direction[1] + y * basis.direction[2]
    np.testing.assert_allclose(origins[row, col], basis.near[0] + x * basis.near[1] + y * basis.near[2], atol=1e-9)
    np.testing.assert_allclose(dirs[row, col], d / np.linalg.norm(d), atol=1e-12)


def test_pack_params_column_major_and_floored_width():
    view, proj = perspective()
    t2w = np.diag([2.0, 3.0, 4.0, 1.0])
    t2w[:3, 3] = (1.0, 2.0, 3.0)
    p = pack_params(view, proj, 64, 32, t2w, (65535.0, -32768.0), (5.0, 5.0), 256, MarchSettings(0.25))
    w2t = np.array(p.world_to_texture).reshape(4, 4).T  # back from column-major
    np.testing.assert_allclose(w2t, np.linalg.inv(t2w), rtol=1e-6)
    assert np.isfinite(p.lut_map[1]) and p.lut_map[1] > 0
    assert list(p.value_map)[:3] == [1.0, 0.0, 256.0]  # the shader's values are stored units
    assert p.lut_map[0] == pytest.approx((5.0 + 32768.0) / 65535.0)  # the window's lo, in stored units
    assert list(p.frame)[:2] == [64.0, 32.0]


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_pack_params_rejects_bad_step(bad):
    view, proj = perspective()
    with pytest.raises(ValueError, match="step"):
        pack_params(view, proj, 4, 4, np.eye(4), (1.0, 0.0), (0.0, 1.0), 16, MarchSettings(bad))


def test_pack_params_rejects_steps_past_loop_cap():
    view, proj = perspective()
    with pytest.raises(ValueError, match="65535"):
        pack_params(view, proj, 4, 4, np.eye(4), (1.0, 0.0), (0.0, 1.0), 16, MarchSettings(0.1, max_steps=70000))


def test_pack_params_converts_data_units_to_stored_units():
    """Window, isovalue and gradient scales go to the shader in stored units (data = stored * scale + offset),
    so subnormal, huge and offset data never meet float32 limits in the shader."""
    view, proj = perspective()
    scale, offset = 2.0**-129, 0.0  # subnormal data stored in [0, 1]
    p = pack_params(view, proj, 4, 4, np.eye(4), (scale, offset), (1e-40, 9e-40), 16,
                    MarchSettings(0.1, isovalue=5e-40), gradient_floor=scale, gradient_max=4 * scale)
    assert p.lut_map[0] == pytest.approx(1e-40 / scale, rel=1e-6)
    assert p.lut_map[1] == pytest.approx(scale / 8e-40, rel=1e-6)
    assert p.mode_params[0] == pytest.approx(5e-40 / scale, rel=1e-6)
    assert (p.mode_params[2], p.mode_params[3]) == (1.0, 4.0)
    p = pack_params(view, proj, 4, 4, np.eye(4), (63.75, 2.0**30), (2.0**30 + 10, 2.0**30 + 50), 16,
                    MarchSettings(0.1, isovalue=2.0**30 + 30))
    assert p.lut_map[0] == pytest.approx(10 / 63.75, rel=1e-6)  # 2^30 + 10 is 2^30 in float32
    assert p.mode_params[0] == pytest.approx(30 / 63.75, rel=1e-6)
