"""Import transfer functions from ParaView colour-map JSON and 3D Slicer ``.vp`` files (pure, no bpy).

Both formats describe VTK transfer functions: control points in **data units**, colours as
display (sRGB-encoded) RGB in [0, 1], opacity per VTK's "scalar opacity unit distance".
How they become a VolRay ``TransferFunction`` (docs/TF_JSON.md, "Importing"):

* Domain: the smallest and largest control-point value of colour and opacity together;
  positions become ``t = (x - lo) / (hi - lo)``.
* Colour: VTK interpolates the given (sRGB-encoded) values in the file's colour space and
  shows the result without colour management. VolRay interpolates in linear RGB, so each
  interval is resampled at ``COLOR_SUBSAMPLES`` points in the file's colour space (ParaView
  ``RGB``, ``HSV``, ``Lab``, ``Diverging``; Slicer: RGB), each sample is decoded from sRGB to
  linear (``colormaps.srgb_to_linear``), and points a straight line reproduces within 1e-5 are
  dropped.
* Opacity: ``alpha_ref`` is VTK's opacity per unit distance; ``L_ref`` is that distance, 1 world
  unit unless the caller passes another (VTK's default; ParaView shows it as "Scalar Opacity
  Unit Distance"; a ``.vp`` or colour-map file does not store it), with ``ref_unit = 'world'``.
  ParaView's per-point midpoint and sharpness are honoured by resampling VTK's Hermite shape.
* Equal positions (a jump) are separated by ``JUMP_WIDTH`` in ``t``.

Everything else the formats hold (Slicer shading, ParaView NaN colour, annotations) has no
VolRay counterpart; it is listed in ``ImportedTF.notes``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from ..core.colormaps import srgb_to_linear
from ..core.tf_graph import simplify_points
from ..core.transfer_function import TransferFunction, TransferFunctionError

__all__ = ["COLOR_SUBSAMPLES", "ImportedTF", "parse_paraview_json", "parse_slicer_vp", "vtk_piecewise"]

COLOR_SUBSAMPLES = 16
OPACITY_SUBSAMPLES = 32
JUMP_WIDTH = 1e-9
PARAVIEW_COLOR_SPACES = ("RGB", "HSV", "Lab", "Diverging")


@dataclass(frozen=True)
class ImportedTF:
    """An imported TF, the name the file gives it, and what was approximated or ignored."""

    tf: TransferFunction
    name: str
    notes: tuple = ()


def _numbers(values, where):
    if not isinstance(values, list):
        raise TransferFunctionError(f"{where} must be a list of numbers, got {type(values).__name__}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite_float(v):
            shown = f"an integer of {len(str(abs(v)))} digits" if isinstance(v, int) else repr(v)
            raise TransferFunctionError(f"{where}[{i}] must be a finite number, got {shown}")
        out.append(float(v))
    return np.array(out, dtype=np.float64)


def _finite_float(v) -> bool:
    """Whether a JSON number is a finite float (an int beyond float's range is not)."""
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _strictly_increasing(t):
    """Separate equal positions by JUMP_WIDTH, keeping them in [0, 1]."""
    t = np.array(t, dtype=np.float64)
    for i in range(1, len(t)):
        t[i] = max(t[i], t[i - 1] + JUMP_WIDTH)
    if len(t) and t[-1] > 1.0:
        t[-1] = 1.0
        for i in range(len(t) - 2, -1, -1):
            t[i] = min(t[i], t[i + 1] - JUMP_WIDTH)
    return t


def _check_sorted(x, where):
    with np.errstate(over="ignore"):  # x values near +-1e308: their difference may be inf, which is not < 0
        decreasing = np.diff(x) < 0
    if np.any(decreasing):
        k = int(np.argmax(decreasing)) + 1
        raise TransferFunctionError(f"{where}: point {k} (x = {float(x[k])!r}) is below the previous one; "
                                    "x values must not decrease")


# -- VTK interpolation shapes --------------------------------------------------------------------


def vtk_piecewise(s, y1, y2, midpoint=0.5, sharpness=0.0):
    """VTK's value between two nodes at normalised position ``s`` in [0, 1] (vtkPiecewiseFunction).

    ``midpoint`` is where the curve reaches the mean of ``y1, y2``; ``sharpness`` 0 is linear,
    1 a step at the midpoint, in between a Hermite curve with tangents ``(1 - sharpness) (y2 - y1)``.

    >>> vtk_piecewise(np.array([0.0, 0.25, 0.5]), 0.0, 1.0).tolist()
    [0.0, 0.25, 0.5]
    >>> vtk_piecewise(np.array([0.4, 0.6]), 0.0, 1.0, sharpness=1.0).tolist()
    [0.0, 1.0]
    """
    s = np.asarray(s, dtype=np.float64)
    m = min(max(midpoint, 1e-5), 1.0 - 1e-5)
    s = np.where(s < m, 0.5 * s / m, 0.5 + 0.5 * (s - m) / (1.0 - m))
    if sharpness > 0.99:
        return np.where(s < 0.5, y1, y2).astype(np.float64)
    if sharpness < 0.01:
        return (1.0 - s) * y1 + s * y2
    power = 1.0 + 10.0 * sharpness
    s = np.where(s < 0.5, 0.5 * (2.0 * s) ** power, np.where(s > 0.5, 1.0 - 0.5 * (2.0 * (1.0 - s)) ** power, s))
    ss, sss = s * s, s * s * s
    h1, h2, h3, h4 = 2 * sss - 3 * ss + 1, -2 * sss + 3 * ss, sss - 2 * ss + s, sss - ss
    tangent = (1.0 - sharpness) * (y2 - y1)
    value = h1 * y1 + h2 * y2 + (h3 + h4) * tangent
    return np.clip(value, min(y1, y2), max(y1, y2))


def _rgb_to_hsv(rgb):
    r, g, b = rgb
    mx, mn = max(rgb), min(rgb)
    v = mx
    s = 0.0 if mx == 0 else (mx - mn) / mx
    if mx == mn:
        return np.array([0.0, s, v])
    d = mx - mn
    if mx == r:
        h = ((g - b) / d) / 6.0
    elif mx == g:
        h = (2.0 + (b - r) / d) / 6.0
    else:
        h = (4.0 + (r - g) / d) / 6.0
    return np.array([h % 1.0, s, v])


def _hsv_to_rgb(h, s, v):
    h = (h % 1.0) * 6.0
    i = int(math.floor(h)) % 6
    f = h - math.floor(h)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


_WHITE = np.array([0.9505, 1.0, 1.089])  # D65, as VTK's vtkMath
_RGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])


def _rgb_to_lab(rgb):
    xyz = (_RGB_TO_XYZ @ srgb_to_linear(np.clip(rgb, 0.0, 1.0))) / _WHITE
    f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16.0 / 116.0)
    return np.array([116.0 * f[1] - 16.0, 500.0 * (f[0] - f[1]), 200.0 * (f[1] - f[2])])


def _lab_to_rgb(lab):
    fy = (lab[0] + 16.0) / 116.0
    f = np.array([lab[1] / 500.0 + fy, fy, fy - lab[2] / 200.0])
    xyz = np.where(f**3 > 0.008856, f**3, (f - 16.0 / 116.0) / 7.787) * _WHITE
    linear = np.clip(np.linalg.solve(_RGB_TO_XYZ, xyz), 0.0, None)
    from ..core.colormaps import linear_to_srgb

    return np.clip(linear_to_srgb(linear), 0.0, 1.0)


def _lab_to_msh(lab):
    m = float(np.linalg.norm(lab))
    return np.array([m, math.acos(lab[0] / m) if m > 0 else 0.0, math.atan2(lab[2], lab[1])])


def _msh_to_lab(msh):
    m, s, h = msh
    return np.array([m * math.cos(s), m * math.sin(s) * math.cos(h), m * math.sin(s) * math.sin(h)])


def _adjust_hue(msh, unsat_m):
    if msh[0] >= unsat_m - 0.1:
        return msh[2]
    spin = msh[1] * math.sqrt(unsat_m**2 - msh[0] ** 2) / (msh[0] * math.sin(msh[1]))
    return msh[2] + spin if msh[2] > -math.pi / 3 else msh[2] - spin


def _diverging(s, rgb1, rgb2):
    """Moreland's diverging interpolation (VTK's ``Diverging`` colour space)."""
    msh1, msh2 = _lab_to_msh(_rgb_to_lab(rgb1)), _lab_to_msh(_rgb_to_lab(rgb2))
    hue_gap = abs(msh1[2] - msh2[2])
    hue_gap = min(hue_gap, 2 * math.pi - hue_gap)
    if msh1[1] > 0.05 and msh2[1] > 0.05 and hue_gap > math.pi / 3:
        mid = max(msh1[0], msh2[0], 88.0)
        if s < 0.5:
            msh2, s = np.array([mid, 0.0, 0.0]), 2.0 * s
        else:
            msh1, s = np.array([mid, 0.0, 0.0]), 2.0 * s - 1.0
    if msh1[1] < 0.05 <= msh2[1]:
        msh1[2] = _adjust_hue(msh2, msh1[0])
    elif msh2[1] < 0.05 <= msh1[1]:
        msh2[2] = _adjust_hue(msh1, msh2[0])
    return _lab_to_rgb(_msh_to_lab((1.0 - s) * msh1 + s * msh2))


def _interpolate_color(space, s, rgb1, rgb2):
    if space == "RGB":
        return (1.0 - s) * rgb1 + s * rgb2
    if space == "HSV":
        h1, h2 = _rgb_to_hsv(rgb1), _rgb_to_hsv(rgb2)
        if abs(h1[0] - h2[0]) > 0.5:  # VTK's HSVWrap (on by default): go the short way round
            if h1[0] > h2[0]:
                h1[0] -= 1.0
            else:
                h2[0] -= 1.0
        return _hsv_to_rgb(*((1.0 - s) * h1 + s * h2))
    if space == "Lab":
        return _lab_to_rgb((1.0 - s) * _rgb_to_lab(rgb1) + s * _rgb_to_lab(rgb2))
    return _diverging(s, rgb1, rgb2)


def _color_points(x, rgb, lo, hi, space):
    """Linear-RGB control points ``(t, r, g, b)`` reproducing VTK's interpolation of sRGB points."""
    xs, colors = [x[0]], [rgb[0]]
    for i in range(len(x) - 1):
        if x[i + 1] == x[i]:
            xs.append(x[i + 1])
            colors.append(rgb[i + 1])
            continue
        for k in range(1, COLOR_SUBSAMPLES + 1):
            s = k / COLOR_SUBSAMPLES
            xs.append(x[i] + s * (x[i + 1] - x[i]))
            colors.append(np.clip(_interpolate_color(space, s, rgb[i], rgb[i + 1]), 0.0, 1.0))
    t = _strictly_increasing(_positions(np.array(xs), lo, hi))
    points = np.column_stack([t, srgb_to_linear(np.array(colors))])
    return simplify_points(points, tolerance=1e-5)


def _positions(x, lo, hi):
    return np.zeros_like(x) if hi == lo else np.clip((x - lo) / (hi - lo), 0.0, 1.0)


def _opacity_points(x, y, midpoint, sharpness, lo, hi):
    if np.all(midpoint == 0.5) and np.all(sharpness == 0.0):
        xs, ys = x, y
    else:
        xs, ys = [x[0]], [y[0]]
        for i in range(len(x) - 1):
            if x[i + 1] == x[i]:
                xs.append(x[i + 1])
                ys.append(y[i + 1])
                continue
            if sharpness[i] > 0.99:  # a step at the midpoint: keep it a jump, not a sampled ramp
                xm = x[i] + min(max(midpoint[i], 1e-5), 1.0 - 1e-5) * (x[i + 1] - x[i])
                xs.extend([xm, xm, x[i + 1]])
                ys.extend([y[i], y[i + 1], y[i + 1]])
                continue
            s = np.arange(1, OPACITY_SUBSAMPLES + 1) / OPACITY_SUBSAMPLES
            xs.extend(x[i] + s * (x[i + 1] - x[i]))
            ys.extend(vtk_piecewise(s, y[i], y[i + 1], midpoint[i], sharpness[i]))
        xs, ys = np.array(xs), np.array(ys)
    t = _strictly_increasing(_positions(np.asarray(xs), lo, hi))
    return simplify_points(np.column_stack([t, ys]), tolerance=1e-6)


def _check_span(lo, hi, where):
    """The domain's width must be a float (x values of +-1e308 are finite, their difference is not)."""
    if not math.isfinite(hi - lo):
        raise TransferFunctionError(f"{where}: the x values span [{lo:g}, {hi:g}], wider than a float can hold")


def _check_unit_distance(unit_distance):
    unit_distance = float(unit_distance)
    if not (math.isfinite(unit_distance) and unit_distance > 0):
        raise TransferFunctionError(f"the opacity unit distance must be a finite number > 0, got {unit_distance!r}")
    return unit_distance


# -- ParaView --------------------------------------------------------------------------------------


def parse_paraview_json(text, name=None, unit_distance=1.0, source="<string>"):
    """Read one colour map of a ParaView colour-map JSON file (File > Export in the preset dialog).

    Parameters
    ----------
    text : str
        The file: a list of objects (or one object) with ``Name``, ``ColorSpace`` (``RGB``,
        ``HSV``, ``Lab`` or ``Diverging``; default ``RGB``), ``RGBPoints`` ``[x, r, g, b, ...]``
        and optionally ``Points`` ``[x, opacity, midpoint, sharpness, ...]``.
    name : str, optional
        Which entry to take; default the first one with ``RGBPoints``.
    unit_distance : float, optional
        ParaView's "Scalar Opacity Unit Distance" in world units: becomes ``L_ref``.
    source : str, optional
        File name for messages.

    Returns
    -------
    ImportedTF
        Without ``Points`` the opacity is a ramp 0 -> 1 over the colour range (ParaView's default).

    Raises
    ------
    TransferFunctionError
        With a message that starts with ``source`` and names the entry and key.

    Examples
    --------
    >>> doc = '[{"Name": "ramp", "ColorSpace": "RGB", "RGBPoints": [0, 0, 0, 0, 100, 1, 1, 1],'
    >>> doc += ' "Points": [0, 0, 0.5, 0, 100, 0.8, 0.5, 0]}]'
    >>> imp = parse_paraview_json(doc)
    >>> imp.name, imp.tf.domain, imp.tf.opacity_points, imp.tf.ref_unit
    ('ramp', (0.0, 100.0), ((0.0, 0.0), (1.0, 0.8)), 'world')
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TransferFunctionError(f"{source}: not valid JSON: {exc.msg} at line {exc.lineno}, "
                                    f"column {exc.colno}") from exc
    except ValueError as exc:  # an integer of more than 4300 digits (Python's int limit)
        raise TransferFunctionError(f"{source}: not a usable colour-map JSON: {exc}") from None
    except RecursionError:  # arrays or objects nested thousands deep
        raise TransferFunctionError(f"{source}: not a usable colour-map JSON: nested too deeply") from None
    entries = doc if isinstance(doc, list) else [doc]
    if not entries or not all(isinstance(e, dict) for e in entries):
        raise TransferFunctionError(f"{source}: expected a list of colour-map objects")
    if name is not None:
        chosen = [e for e in entries if e.get("Name") == name]
        if not chosen:
            names = ", ".join(repr(e.get("Name")) for e in entries)
            raise TransferFunctionError(f"{source}: no colour map named {name!r}; the file has {names}")
        entry = chosen[0]
    else:
        with_points = [e for e in entries if "RGBPoints" in e]
        if not with_points:
            indexed = any("IndexedColors" in e for e in entries)
            hint = " (categorical IndexedColors maps are not supported)" if indexed else ""
            raise TransferFunctionError(f"{source}: no colour map with RGBPoints{hint}")
        entry = with_points[0]
    label = entry.get("Name") or "<unnamed>"
    try:
        return _paraview_entry(entry, label, _check_unit_distance(unit_distance))
    except TransferFunctionError as exc:
        raise TransferFunctionError(f"{source}: {label!r}: {exc}") from exc


def _paraview_entry(entry, label, unit_distance):
    notes = []
    if "RGBPoints" not in entry:
        raise TransferFunctionError("has no RGBPoints (categorical IndexedColors maps are not supported)")
    space = entry.get("ColorSpace", "RGB")
    if space not in PARAVIEW_COLOR_SPACES:
        raise TransferFunctionError(f"ColorSpace {space!r} is not supported; supported: "
                                    f"{', '.join(PARAVIEW_COLOR_SPACES)}")
    rgb_values = _numbers(entry["RGBPoints"], "RGBPoints")
    if len(rgb_values) == 0 or len(rgb_values) % 4:
        raise TransferFunctionError(f"RGBPoints must hold x, r, g, b per point (a multiple of 4 numbers), "
                                    f"got {len(rgb_values)}")
    rgb_values = rgb_values.reshape(-1, 4)
    if np.any((rgb_values[:, 1:] < 0) | (rgb_values[:, 1:] > 1)):
        raise TransferFunctionError("RGBPoints colours must be in [0, 1]")
    _check_sorted(rgb_values[:, 0], "RGBPoints")
    if "Points" in entry:
        op = _numbers(entry["Points"], "Points")
        if len(op) == 0 or len(op) % 4:
            raise TransferFunctionError(f"Points must hold x, opacity, midpoint, sharpness per point "
                                        f"(a multiple of 4 numbers), got {len(op)}")
        op = op.reshape(-1, 4)
        if np.any((op[:, 1:] < 0) | (op[:, 1:] > 1)):
            raise TransferFunctionError("Points: opacity, midpoint and sharpness must be in [0, 1]")
        _check_sorted(op[:, 0], "Points")
    else:
        lo_c, hi_c = rgb_values[0, 0], rgb_values[-1, 0]
        op = np.array([[lo_c, 0.0, 0.5, 0.0], [hi_c, 1.0, 0.5, 0.0]])
        notes.append("no opacity Points: opacity ramps 0 -> 1 over the colour range (ParaView's default)")
    lo = float(min(rgb_values[0, 0], op[0, 0]))
    hi = float(max(rgb_values[-1, 0], op[-1, 0]))
    _check_span(lo, hi, "RGBPoints and Points")
    colors = _color_points(rgb_values[:, 0], rgb_values[:, 1:], lo, hi, space)
    opacity = _opacity_points(op[:, 0], op[:, 1], op[:, 2], op[:, 3], lo, hi)
    notes.append(f"colours decoded from sRGB to linear RGB, {space} interpolation resampled "
                 f"({len(colors)} points)")
    notes.append(f"opacity per {unit_distance:g} world unit (L_ref)")
    for key in ("NanColor", "Annotations", "IndexedColors"):
        if key in entry:
            notes.append(f"{key} ignored (no VolRay counterpart)")
    tf = TransferFunction(domain=(lo, hi), color_points=colors, opacity_points=opacity,
                          ref_length=unit_distance, ref_unit="world")
    return ImportedTF(tf=tf, name=label, notes=tuple(notes))


# -- 3D Slicer -------------------------------------------------------------------------------------


def _vp_function(line, width, where):
    try:
        values = [float(v) for v in line.split()]
    except ValueError as exc:
        raise TransferFunctionError(f"{where}: expected numbers, got {line.strip()!r}") from exc
    if not values:
        raise TransferFunctionError(f"{where}: the line is empty")
    count = values[0]
    if not math.isfinite(count) or count != int(count) or int(count) != len(values) - 1:
        raise TransferFunctionError(f"{where}: starts with the count {count:g} but {len(values) - 1} values follow")
    count = int(count)
    if count == 0 or count % width:
        raise TransferFunctionError(f"{where}: {count} values is not a multiple of {width} (one point is {width})")
    points = np.array(values[1:]).reshape(-1, width)
    if not np.all(np.isfinite(points)):
        raise TransferFunctionError(f"{where}: values must be finite")
    _check_sorted(points[:, 0], where)
    return points


def parse_slicer_vp(text, unit_distance=1.0, source="<string>", name=""):
    """Read a 3D Slicer volume-property (``.vp``) file.

    The format (vtkMRMLVolumePropertyStorageNode) is nine lines: interpolation type (0 nearest,
    1 linear), shade (0/1), diffuse, ambient, specular, specular power, then the scalar opacity
    ``count x0 o0 x1 o1 ...``, the gradient opacity ``count g0 o0 ...`` and the colour transfer
    ``count x0 r0 g0 b0 ...``, where ``count`` is the number of values after it.

    Parameters
    ----------
    text : str
        The file's text.
    unit_distance : float, optional
        The scalar opacity unit distance in world units (VTK's default 1; not stored in the file).
    source : str, optional
        File name for messages.
    name : str, optional
        Name for the result (e.g. the file's stem).

    Returns
    -------
    ImportedTF
        A gradient opacity that is 1 everywhere (Slicer's default ``4 0 1 255 1``) is no
        modulation and is dropped, so it costs nothing; any other becomes
        ``gradient_opacity_points`` (gradient magnitude read as data units per world unit).

    Examples
    --------
    >>> vp = "1\\n0\\n0.7\\n0.1\\n0.2\\n10\\n4 0 0 100 0.5\\n4 0 1 255 1\\n8 0 0 0 0 100 1 1 1\\n"
    >>> imp = parse_slicer_vp(vp)
    >>> imp.tf.domain, imp.tf.opacity_points, imp.tf.gradient_opacity_points
    ((0.0, 100.0), ((0.0, 0.0), (1.0, 0.5)), None)
    """
    try:
        return _slicer_vp(text, _check_unit_distance(unit_distance), name)
    except TransferFunctionError as exc:
        raise TransferFunctionError(f"{source}: {exc}") from exc


_VP_HEADER = ("interpolation type", "shade", "diffuse", "ambient", "specular", "specular power")


def _slicer_vp(text, unit_distance, name):
    lines = text.splitlines()
    if len(lines) < 9:
        raise TransferFunctionError(f"a .vp file has 9 lines (6 settings, scalar opacity, gradient opacity, colour), "
                                    f"this one has {len(lines)}")
    header = {}
    for key, line in zip(_VP_HEADER, lines[:6]):
        try:
            header[key] = float(line.split()[0])
        except (ValueError, IndexError) as exc:
            raise TransferFunctionError(f"line {_VP_HEADER.index(key) + 1} ({key}): expected a number, "
                                        f"got {line.strip()!r}") from exc
    scalar = _vp_function(lines[6], 2, "line 7 (scalar opacity)")
    gradient = _vp_function(lines[7], 2, "line 8 (gradient opacity)")
    color = _vp_function(lines[8], 4, "line 9 (colour transfer)")
    if np.any((scalar[:, 1] < 0) | (scalar[:, 1] > 1)):
        raise TransferFunctionError("line 7 (scalar opacity): opacities must be in [0, 1]")
    if np.any((gradient[:, 1] < 0) | (gradient[:, 1] > 1)) or np.any(gradient[:, 0] < 0):
        raise TransferFunctionError("line 8 (gradient opacity): magnitudes must be >= 0 and opacities in [0, 1]")
    if np.any((color[:, 1:] < 0) | (color[:, 1:] > 1)):
        raise TransferFunctionError("line 9 (colour transfer): colours must be in [0, 1]")
    lo = float(min(scalar[0, 0], color[0, 0]))
    hi = float(max(scalar[-1, 0], color[-1, 0]))
    _check_span(lo, hi, "lines 7 and 9")
    colors = _color_points(color[:, 0], color[:, 1:], lo, hi, "RGB")
    ones = np.zeros(len(scalar))
    opacity = _opacity_points(scalar[:, 0], scalar[:, 1], ones + 0.5, ones, lo, hi)
    notes = [f"colours decoded from sRGB to linear RGB ({len(colors)} points)",
             f"opacity per {unit_distance:g} world unit (L_ref; the scalar opacity unit distance)"]
    gradient_points = None
    if np.all(gradient[:, 1] == 1.0):
        notes.append("gradient opacity is 1 everywhere: no modulation")
    else:
        g = _strictly_increasing_raw(gradient[:, 0])
        gradient_points = tuple((float(a), float(b)) for a, b in zip(g, gradient[:, 1]))
        notes.append("gradient opacity kept (gradient magnitude in data units per world unit)")
    ignored = [f"{k} {header[k]:g}" for k in _VP_HEADER]
    notes.append(f"ignored (VolRay's composite mode has no shading; it always interpolates trilinearly): "
                 f"{', '.join(ignored)}")
    tf = TransferFunction(domain=(lo, hi), color_points=colors, opacity_points=opacity, ref_length=unit_distance,
                          ref_unit="world", gradient_opacity_points=gradient_points)
    return ImportedTF(tf=tf, name=name, notes=tuple(notes))


def _strictly_increasing_raw(x):
    x = np.array(x, dtype=np.float64)
    for i in range(1, len(x)):
        x[i] = max(x[i], x[i - 1] + max(abs(x[i - 1]), 1.0) * JUMP_WIDTH)
    return x
