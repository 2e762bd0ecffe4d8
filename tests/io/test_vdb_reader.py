"""VDB reader through OpenVDB's Python module: axes, transform, grid choice, types, level sets, budget, errors.

Skipped only when neither ``openvdb`` nor ``bpy`` (which bundles it) can be imported.
"""

import doctest
import math

import numpy as np
import pytest
from reader_samples import (
    SPACING,
    asymmetric,
    expected_index_to_object,
    openvdb_or_skip,
    rotation_z,
    world,
    write_vdb,
)

from volray.addon.io import vdb as vdb_reader
from volray.addon.io.errors import VolumeReadError


@pytest.fixture(scope="module")
def openvdb():
    return openvdb_or_skip()


def test_module_imports_without_bpy_or_openvdb():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['bpy'] = None; sys.modules['openvdb'] = None\n"
        "import tools\nfrom volray.addon.io import vdb\n"
        "try:\n    vdb.import_openvdb()\nexcept vdb.VolumeReadError as e:\n    print('refused:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=_root(), check=True)
    assert "refused: reading .vdb files needs OpenVDB's Python module" in out.stdout


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[2]


def test_doctests(openvdb):
    result = doctest.testmod(vdb_reader, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_asymmetric_volume_offset_box_and_transform(tmp_path, openvdb):
    expected = asymmetric(np.float32)  # voxel (0, 0, 0) equals the background: inactive, but inside the box
    vol = vdb_reader.read_vdb(write_vdb(tmp_path, expected, lo=(3, -2, 7)))
    assert vol.array.shape == (2, 3, 5)
    np.testing.assert_array_equal(vol.array, expected)
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(), atol=1e-12)
    np.testing.assert_allclose(world(vol, (4, 2, 1)), [10 + 2.0, -20 + 0.5, 30 + 2.0])
    assert vol.metadata["bbox_min"] == (3, -2, 7) and vol.metadata["bbox_max"] == (7, 0, 8)
    assert vol.metadata["grid"] == "density" and vol.metadata["level_set"] is False
    assert vol.metadata["background"] == 0.0 and vol.metadata["downsample"] == 1


def test_rotated_transform_matches_openvdb_index_to_world(tmp_path, openvdb):
    direction = rotation_z(25)
    path = write_vdb(tmp_path, asymmetric(np.float32), direction=direction, lo=(-4, 9, 0))
    vol = vdb_reader.read_vdb(path)
    np.testing.assert_allclose(vol.index_to_object, expected_index_to_object(direction), atol=1e-12)
    grid = openvdb.read(str(path), "density")
    for ijk in [(0, 0, 0), (4, 2, 1), (1, 2, 0)]:
        in_grid = tuple(float(a + b) for a, b in zip(ijk, (-4, 9, 0), strict=True))
        np.testing.assert_allclose(world(vol, ijk), grid.transform.indexToWorld(in_grid), atol=1e-12)


def test_list_grids(tmp_path, openvdb):
    density = openvdb.FloatGrid()
    density.name = "density"
    density.copyFromArray(np.ones((4, 3, 2), np.float32), ijk=(1, 2, 3))
    density.transform = openvdb.createLinearTransform(0.25)
    sphere = openvdb.createLevelSetSphere(radius=3.0, center=(0, 0, 0), voxelSize=0.5, halfWidth=3.0)
    sphere.name = "surface"
    points = openvdb.PointDataGrid()
    points.name = "points"
    path = tmp_path / "many.vdb"
    openvdb.write(str(path), [density, sphere, points])
    infos = {info.name: info for info in vdb_reader.list_grids(path)}
    assert set(infos) == {"density", "surface", "points"}
    d = infos["density"]
    assert (d.value_type, d.grid_class, d.active_voxel_count) == ("float", "unknown", 24)
    assert (d.bbox_min, d.bbox_max, d.dense_shape_xyz, d.voxel_size) == ((1, 2, 3), (4, 4, 4), (4, 3, 2), (0.25,) * 3)
    assert infos["surface"].is_level_set and infos["surface"].supported
    assert not infos["points"].supported


def test_default_grid_is_density_else_first_float(tmp_path, openvdb):
    def grid(cls, name, value):
        g = cls()
        g.name = name
        g.copyFromArray(np.full((2, 2, 2), value, dtype={openvdb.Int32Grid: np.int32}.get(cls, np.float32)))
        return g

    path = tmp_path / "a.vdb"
    openvdb.write(str(path), [grid(openvdb.FloatGrid, "temperature", 3), grid(openvdb.FloatGrid, "density", 7)])
    assert vdb_reader.read_vdb(path).metadata["grid"] == "density"
    assert vdb_reader.read_vdb(path, grid="temperature").array.max() == 3
    openvdb.write(str(path), [grid(openvdb.Int32Grid, "a_flags", 1), grid(openvdb.FloatGrid, "heat", 2)])
    assert vdb_reader.read_vdb(path).metadata["grid"] == "heat"
    openvdb.write(str(path), [grid(openvdb.Int32Grid, "labels", 5)])
    vol = vdb_reader.read_vdb(path)
    assert vol.metadata["grid"] == "labels" and vol.array.dtype == np.int32 and vol.array.max() == 5


@pytest.mark.parametrize(
    "grid_type, copy_dtype, result_dtype",
    [("DoubleGrid", np.float64, np.float64), ("Int32Grid", np.int32, np.int32), ("Int64Grid", np.int64, np.int64),
     ("BoolGrid", np.bool_, np.uint8)],
)  # fmt: skip
def test_scalar_value_types(tmp_path, openvdb, grid_type, copy_dtype, result_dtype):
    expected = asymmetric(np.float64) % 2 if copy_dtype is np.bool_ else asymmetric(np.float64)
    g = getattr(openvdb, grid_type)()
    g.name = "density"
    g.copyFromArray(np.ascontiguousarray(expected.transpose(2, 1, 0).astype(copy_dtype)))
    path = tmp_path / "t.vdb"
    openvdb.write(str(path), g)
    vol = vdb_reader.read_vdb(path)
    assert vol.array.dtype == result_dtype
    # Bool: only True voxels are active, so the box is x = 1..3; compare that part.
    lo, hi = vol.metadata["bbox_min"], vol.metadata["bbox_max"]
    box = expected[lo[2] : hi[2] + 1, lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
    assert vol.array.shape == (box.shape if copy_dtype is np.bool_ else (2, 3, 5)) == box.shape
    np.testing.assert_array_equal(vol.array, box.astype(result_dtype))


def test_vector_grid_is_read_as_magnitude(tmp_path, openvdb):
    vectors = np.zeros((5, 3, 2, 3), np.float32)  # [i, j, k, component]
    vectors[..., 0] = 3.0
    vectors[..., 1] = 4.0
    vectors[4, 2, 1] = (0.0, 0.0, 12.0)
    g = openvdb.Vec3SGrid()
    g.name = "velocity"
    g.copyFromArray(vectors)
    path = tmp_path / "v.vdb"
    openvdb.write(str(path), g)
    vol = vdb_reader.read_vdb(path)
    assert vol.metadata["vector_magnitude"] is True and vol.array.dtype == np.float32
    assert vol.array.shape == (2, 3, 5) and vol.array[1, 2, 4] == 12.0
    assert np.all(vol.array[0] == 5.0)


def test_level_set_is_flagged_for_an_isosurface(tmp_path, openvdb):
    sphere = openvdb.createLevelSetSphere(radius=2.0, center=(0, 0, 0), voxelSize=0.25, halfWidth=3.0)
    sphere.name = "surface"
    path = tmp_path / "ls.vdb"
    openvdb.write(str(path), sphere)
    vol = vdb_reader.read_vdb(path)
    assert vol.metadata["level_set"] is True and vol.metadata["iso_value"] == 0.0
    assert vol.metadata["grid_class"] == "level set"
    background = vol.metadata["background"]
    assert background == pytest.approx(0.75)  # half width 3 voxels * 0.25
    centre = np.linalg.solve(vol.index_to_object, [0, 0, 0, 1])[:3].round().astype(int)
    assert vol.array[centre[2], centre[1], centre[0]] == pytest.approx(-background)  # deep inside: -background
    assert vol.array[0, 0, 0] == pytest.approx(background)  # box corner: outside
    # The zero crossing sits at the radius: the voxel nearest (2, 0, 0) has a distance close to 0.
    i, j, k = np.linalg.solve(vol.index_to_object, [2.0, 0, 0, 1])[:3].round().astype(int)
    assert abs(vol.array[k, j, i]) < 0.25


def test_memory_budget_refusal_names_the_sizes(tmp_path, openvdb):
    path = write_vdb(tmp_path, asymmetric(np.float32) + 1)
    with pytest.raises(VolumeReadError, match="needs a 5x3x2 float32 array = 0.0 MiB, over the memory budget"):
        vdb_reader.read_vdb(path, memory_budget_bytes=64)


def test_downsample_averages_blocks_and_keeps_the_placement(tmp_path, openvdb):
    rng = np.random.default_rng(3)
    fine = rng.uniform(1, 2, size=(7, 6, 9)).astype(np.float32)  # [k, j, i]: odd sizes leave partial blocks
    path = write_vdb(tmp_path, fine, lo=(2, 0, -3))
    full = vdb_reader.read_vdb(path)
    budget = math.ceil(9 / 2) * math.ceil(6 / 2) * math.ceil(7 / 2) * 4
    vol = vdb_reader.read_vdb(path, memory_budget_bytes=budget, downsample=True)
    assert vol.metadata["downsample"] == 2 and vol.array.shape == (4, 3, 5)
    padded = np.zeros((8, 6, 10))  # outside the box is the background, 0
    padded[:7, :6, :9] = fine
    expected = padded.reshape(4, 2, 3, 2, 5, 2).mean(axis=(1, 3, 5))
    np.testing.assert_allclose(vol.array, expected, rtol=1e-6)
    # Coarse voxel (I, J, K) sits at the centre of its fine block.
    fine_centre = np.mean([world(full, (2 + a, 2 + b, 0 + c)) for a in (0, 1) for b in (0, 1) for c in (0, 1)], axis=0)
    np.testing.assert_allclose(world(vol, (1, 1, 0)), fine_centre, atol=1e-12)
    np.testing.assert_allclose(vol.spacing, np.array(SPACING) * 2)


def test_downsample_factor_is_the_smallest_that_fits(tmp_path, openvdb):
    path = write_vdb(tmp_path, np.ones((8, 8, 8), np.float32), lo=(0, 0, 0))
    assert vdb_reader.read_vdb(path, memory_budget_bytes=8 * 8 * 8 * 4, downsample=True).metadata["downsample"] == 1
    assert vdb_reader.read_vdb(path, memory_budget_bytes=27 * 4, downsample=True).metadata["downsample"] == 3
    vol = vdb_reader.read_vdb(path, memory_budget_bytes=4, downsample=True)
    assert vol.metadata["downsample"] == 8 and vol.array.shape == (1, 1, 1) and vol.array[0, 0, 0] == 1.0


def test_empty_grid(tmp_path, openvdb):
    g = openvdb.FloatGrid()
    g.name = "density"
    path = tmp_path / "e.vdb"
    openvdb.write(str(path), g)
    with pytest.raises(VolumeReadError, match="grid 'density' is empty"):
        vdb_reader.read_vdb(path)
    assert vdb_reader.list_grids(path)[0].bbox_min is None


def test_missing_grid_name_lists_the_available_ones(tmp_path, openvdb):
    path = write_vdb(tmp_path, asymmetric(np.float32))
    with pytest.raises(VolumeReadError, match=r"no grid named 'smoke'; the file has 'density' \(float\)"):
        vdb_reader.read_vdb(path, grid="smoke")


def test_unsupported_grid_and_transform(tmp_path, openvdb):
    points = openvdb.PointDataGrid()
    points.name = "points"
    path = tmp_path / "p.vdb"
    openvdb.write(str(path), points)
    with pytest.raises(VolumeReadError, match="no grid VolRay can read; the file has 'points'"):
        vdb_reader.read_vdb(path)
    with pytest.raises(VolumeReadError, match="value type .* which VolRay cannot read"):
        vdb_reader.read_vdb(path, grid="points")
    g = openvdb.FloatGrid()
    g.name = "density"
    g.copyFromArray(np.ones((2, 2, 2), np.float32))
    g.transform = openvdb.createFrustumTransform((0, 0, 0), (10, 10, 10), 0.5, 2.0)
    openvdb.write(str(path), g)
    with pytest.raises(VolumeReadError, match="Frustum.* transform \\(not linear\\)"):
        vdb_reader.read_vdb(path)


@pytest.mark.parametrize("keep", [0, 8, 100, 300, 400, 1000, -200])
def test_truncated_file(tmp_path, openvdb, keep):
    rng = np.random.default_rng(0)
    path = write_vdb(tmp_path, rng.uniform(1, 2, (20, 30, 40)).astype(np.float32))
    data = path.read_bytes()
    path.write_bytes(data[:keep])
    with pytest.raises(VolumeReadError, match="truncated|no grids"):
        vdb_reader.read_vdb(path)


def test_corrupt_and_missing_files(tmp_path, openvdb):
    junk = tmp_path / "junk.vdb"
    junk.write_bytes(b"definitely not a vdb file" * 40)
    with pytest.raises(VolumeReadError, match="not a VDB file"):
        vdb_reader.read_vdb(junk)
    junk.write_bytes(b"")
    with pytest.raises(VolumeReadError, match="not a VDB file"):
        vdb_reader.read_vdb(junk)
    with pytest.raises(VolumeReadError, match="not found"):
        vdb_reader.list_grids(tmp_path / "missing.vdb")


def test_values_match_openvdb_copy_to_array(tmp_path, openvdb):
    """The slab-wise extraction equals one plain copyToArray of the whole box, transposed."""
    rng = np.random.default_rng(7)
    ijk = rng.uniform(0.5, 1, (70, 33, 21)).astype(np.float32)
    g = openvdb.FloatGrid()
    g.name = "density"
    g.copyFromArray(ijk, ijk=(-5, 2, 1))
    path = tmp_path / "big.vdb"
    openvdb.write(str(path), g)
    old_slab = vdb_reader._SLAB_BYTES
    vdb_reader._SLAB_BYTES = 33 * 21 * 4 * 4  # force several slabs, the last one partial
    try:
        vol = vdb_reader.read_vdb(path)
    finally:
        vdb_reader._SLAB_BYTES = old_slab
    np.testing.assert_array_equal(vol.array, ijk.transpose(2, 1, 0))
    assert vol.array.flags.c_contiguous


def test_corrupt_grid_header_is_caught_before_openvdb(tmp_path, openvdb):
    """Garbage counts in a grid's header made OpenVDB loop for minutes; the structure check refuses at once."""
    path = write_vdb(tmp_path, asymmetric(np.float32) + 1)
    data = bytearray(path.read_bytes())
    count_at = data.index(b"file_bbox_max") - 8  # int32 metadata count, then the first name's uint32 length
    data[count_at : count_at + 4] = (2**31 - 1).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(VolumeReadError, match="grid 0 metadata count 2147483647"):
        vdb_reader.read_vdb(path)


# A child process reads the grid: OpenVDB's copyToArray segfaults on boxes past index +-2^30, which must not take
# the test run down with it.
_FAR_READER = """
import json, sys
import numpy as np
import tools
from volray.addon.io import vdb
from volray.addon.io.errors import VolumeReadError

openvdb = vdb.import_openvdb()
path, lo = sys.argv[1], tuple(int(v) for v in sys.argv[2].split(","))
values = (np.arange(24 * 20 * 16, dtype=np.float32).reshape(24, 20, 16) + 1)  # [i, j, k]
grid = openvdb.FloatGrid(); grid.name = "density"; grid.copyFromArray(values, ijk=lo)
grid.transform = openvdb.createLinearTransform(0.5)
openvdb.write(path, grid)
try:
    vol = vdb.read_vdb(path)
    small = vdb.read_vdb(path, downsample=True, memory_budget_bytes=8000)
except VolumeReadError as err:
    print(json.dumps({"error": str(err)}))
else:
    print(json.dumps({"same": bool(np.array_equal(vol.array, values.transpose(2, 1, 0))),
                      "corner": (vol.index_to_object @ [0, 0, 0, 1])[:3].tolist(),
                      "small": [small.metadata["downsample"], list(small.array.shape),
                                float(small.array[0, 0, 0]), (small.index_to_object @ [0, 0, 0, 1])[:3].tolist()]}))
"""


def _read_far(tmp_path, lo):
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FAR_READER, str(tmp_path / "far.vdb"), ",".join(map(str, lo))],
                         capture_output=True, text=True, cwd=_root(), timeout=300)
    assert out.returncode == 0, f"the reader died (exit status {out.returncode}): {out.stderr[-2000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("lo", [(2**30, 5, -7), (3, -(2**30) - 48, 2**30 - 10), (2**31 - 2**14, 0, -(2**31) + 2**14)])
def test_grid_far_from_the_index_origin_is_read_in_place(tmp_path, openvdb, lo):
    got = _read_far(tmp_path, lo)
    assert got.get("same") is True, got
    np.testing.assert_array_equal(got["corner"], np.array(lo, dtype=np.float64) * 0.5)  # exact: 0.5 * int
    factor, shape, first, corner = got["small"]
    assert factor == 2 and shape == [8, 10, 12]
    expected_first = np.mean([1 + k + 16 * j + 320 * i for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    assert first == pytest.approx(expected_first)
    np.testing.assert_allclose(corner, (np.array(lo) + 0.5) * 0.5, rtol=0, atol=1e-6)


def test_grid_at_the_index_limit_is_refused_with_what_to_do(tmp_path, openvdb):
    got = _read_far(tmp_path, (2**31 - 100, 0, 0))
    message = got.get("error", "")
    assert "far.vdb" in message and "'density'" in message and "(2147483548, 0, 0) .. (2147483571, 19, 15)" in message
    assert "re-centre the grid's index space" in message


def test_scalar_grids_share_their_box_but_a_wider_velocity_grid_does_not_grow_it(tmp_path, openvdb):
    """Scalar grids of one transform are read over the union of their active boxes (channels of one grid); a
    vector grid (velocity, active over the whole domain) or a level set does not join, so the density alone is not
    read over the domain (memory, and the downsample factor a budget gives)."""
    density, heat, velocity = openvdb.FloatGrid(), openvdb.FloatGrid(), openvdb.Vec3SGrid()
    density.name, heat.name, velocity.name = "density", "heat", "vel"
    density.copyFromArray(np.ones((4, 4, 4), np.float32), ijk=(10, 10, 10))
    heat.copyFromArray(np.ones((2, 2, 2), np.float32), ijk=(20, 10, 10))
    velocity.copyFromArray(np.ones((40, 40, 40, 3), np.float32), ijk=(0, 0, 0))
    path = tmp_path / "sim.vdb"
    openvdb.write(str(path), [density, heat, velocity])
    vol = vdb_reader.read_vdb(path, grid="density")
    assert vol.array.shape == (4, 4, 12)  # x from 10 to 21 (density and heat), y and z 10 .. 13: not velocity's 40^3
    assert vol.array[:, :, :4].min() == 1.0 and vol.array[:, :, 4:].max() == 0.0  # density's own voxels, in place
    hot = vdb_reader.read_vdb(path, grid="heat").array
    assert hot.shape == (4, 4, 12) and hot[:2, :2, 10:].min() == 1.0 and hot.sum() == 8.0
    assert vdb_reader.read_vdb(path, grid="vel").array.shape == (40, 40, 40)
