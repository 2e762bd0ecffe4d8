"""The benchmark's pure statistics (tools/bench/report.py): what the reported numbers mean."""

import math

import pytest

from tools.bench.report import fit_slope, headline, pareto_front, speedups, time_to_error, timing_stats


def test_timing_stats_median_of_even_count_and_quartiles():
    s = timing_stats([4.0, 1.0, 3.0, 2.0])
    assert s["median"] == 2.5
    assert (s["min"], s["max"], s["runs"]) == (1.0, 4.0, 4)
    assert s["q1"] <= s["median"] <= s["q3"]


def test_timing_stats_rejects_no_runs():
    with pytest.raises(ValueError):
        timing_stats([])


def test_pareto_front_drops_dominated_and_ties_and_nonfinite():
    points = [(1.0, 0.5), (1.0, 0.4), (2.0, 0.4), (3.0, 0.1), (2.5, float("inf")), (0.5, 0.9), (4.0, 0.2)]
    assert pareto_front(points) == [5, 1, 3]


def test_fit_slope_recovers_order_and_ignores_floor():
    steps = [2.0, 1.0, 0.5, 0.25, 0.125]
    errors = [3e-2 * s for s in steps[:3]] + [1e-9, 1e-9]  # first order, then at the reference floor
    slope, intercept = fit_slope(steps, errors, floor=1e-6)
    assert slope == pytest.approx(1.0, abs=1e-12)
    assert math.exp(intercept) == pytest.approx(3e-2)


def test_fit_slope_needs_two_distinct_steps():
    assert all(math.isnan(v) for v in fit_slope([1.0, 1.0], [0.1, 0.2]))
    assert all(math.isnan(v) for v in fit_slope([1.0], [0.1]))


def test_time_to_error_interpolates_log_log_between_bracketing_front_points():
    pts = [(1.0, 1e-1), (10.0, 1e-3), (5.0, 5e-1)]  # the last one is dominated
    assert time_to_error(pts, 1e-2) == pytest.approx(math.sqrt(10.0))
    assert time_to_error(pts, 1e-3) == pytest.approx(10.0)


def test_time_to_error_no_extrapolation():
    assert time_to_error([(2.0, 1e-4), (3.0, 1e-5)], 1e-3) == 2.0  # fastest already good enough
    assert time_to_error([(2.0, 1e-2), (3.0, 5e-3)], 1e-3) is None  # never reached
    assert time_to_error([], 1e-3) is None


def test_speedups_per_target_and_unreached():
    s = speedups([(1.0, 1e-4)], [(8.0, 2e-3)], targets=(1 / 255, 1e-3))
    assert s[f"{1 / 255:.6g}"]["speedup"] == pytest.approx(8.0)
    assert s["0.001"]["peer_seconds"] is None and s["0.001"]["speedup"] is None


def test_headline_pairs_volray_with_each_peer_of_the_scene():
    def rec(renderer, t, e, method="m"):
        return {"renderer": renderer, "scene": "a", "method": method, "family": method,
                "time": {"median": t}, "error": {"max_abs": e}}

    results = {"scenes": {"a": {}}, "records": [rec("volray", 0.1, 1e-4), rec("volray", 0.05, 1e-2),
                                                rec("volray", 0.01, 0.0, method="fetch_only"),
                                                rec("vtk", 1.0, 1e-4), rec("cycles", 5.0, 1e-1)]}
    rows = {r["peer"]: r["speedups"] for r in headline(results)}
    assert set(rows) == {"vtk", "cycles"}
    # VolRay reaches 1e-3 half way (log-log) between 0.05 s @ 1e-2 and 0.1 s @ 1e-4; fetch_only is no method
    assert rows["vtk"]["0.001"]["volray_seconds"] == pytest.approx(math.sqrt(0.05 * 0.1))
    assert rows["vtk"]["0.001"]["speedup"] == pytest.approx(1.0 / math.sqrt(0.05 * 0.1))
    assert rows["cycles"]["0.001"]["peer_seconds"] is None


def test_at_peer_best_compares_at_the_peers_most_accurate_setting():
    from tools.bench.report import at_peer_best

    best = at_peer_best([(0.01, 1e-1), (0.1, 1e-3)], [(2.0, 5e-2), (8.0, 1e-2), (9.0, float("nan"))])
    assert best["target"] == 1e-2 and best["peer_seconds"] == 8.0
    assert best["volray_seconds"] == pytest.approx(0.01 * 10 ** 0.5)  # half way, log-log
    assert best["speedup"] == pytest.approx(8.0 / (0.01 * 10 ** 0.5))
    assert at_peer_best([(1.0, 1e-1)], [(2.0, 1e-3)])["speedup"] is None  # VolRay never as accurate


def test_update_readme_rewrites_only_between_markers(tmp_path):
    from tests.tools.test_bench_readme import tiny_results
    from tools.bench import report

    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- bench-headline:start (x) -->\nold table\n<!-- bench-headline:end -->\noutro\n")
    report.update_readme(tiny_results(), readme, tmp_path, tmp_path)
    text = readme.read_text()
    assert text.startswith("intro\n<!-- bench-headline:start (x) -->\n**Quick run**")
    assert "old table" not in text and text.endswith("<!-- bench-headline:end -->\noutro\n")
    assert "| box | 8 | vtk |" in text


def test_slopes_leave_out_the_points_at_the_runs_float32_floor():
    """A second-order method whose finest step sits at twice the box's error (the run's float32 floor) is fitted
    over the steps above it; the fit over every step is kept beside it, and the floor used is recorded."""
    import doctest

    from tools.bench import runner

    def record(scene, step, error, width=128):
        return {"renderer": "volray", "scene": scene, "method": "preint", "width": width, "step_voxels": step,
                "error": {"max_abs": error, "rmse": error / 10}}

    steps = [2.0, 1.0, 0.5, 0.25, 0.125]
    ramp = [record("ramp", s, 1e-4 * (s / 2.0) ** 2) for s in steps[:4]] + [record("ramp", 0.125, 1.0e-6)]
    box = [record("box", s, 5.6e-7) for s in steps]
    (box_row, ramp_row) = runner.slopes(ramp + box)
    assert ramp_row["scene"] == "ramp" and ramp_row["points"] == 4
    assert ramp_row["slope"] == pytest.approx(2.0, abs=1e-9) and ramp_row["floor_max_abs"] == pytest.approx(1.12e-6)
    assert ramp_row["slope_all_points"] < 1.9  # the floor point drags the fit over every step
    assert math.isnan(box_row["slope"])  # the box itself is all floor
    # Without a box in the run the fixed fallback floor is used (the floor point sits on it: left out too).
    (alone,) = runner.slopes(ramp)
    assert alone["floor_max_abs"] == runner.FIXED_FLOORS[0] and alone["points"] == 4
    assert doctest.testmod(runner).failed == 0


def test_headline_interpolates_each_method_along_its_own_front():
    """On the CT phantom at 512 x 512, VTK's best max error (4.88e-3) lies between plain sampling's steps 1/4 and 1/8,
    and pre-integration's step 1 lies between them on the front of all methods. A setting of one method is what a
    run can take: VolRay's time is plain sampling's own interpolation (199 ms), not the mixed front's (211 ms)."""
    def rec(renderer, method, t, e):
        return {"renderer": renderer, "scene": "ct", "method": method, "family": method, "width": 512,
                "time": {"median": t}, "error": {"max_abs": e}}

    records = [rec("volray", "plain", 0.116, 1.14e-2), rec("volray", "plain", 0.220, 4.16e-3),
               rec("volray", "preint", 0.1926, 6.88e-3), rec("volray", "preint", 0.333, 1.94e-3),
               rec("vtk", "vtk", 0.593, 4.88e-3)]
    best = headline({"scenes": {"ct": {}}, "records": records})[0]["speedups"]["peer_best"]
    w = math.log(4.88e-3 / 1.14e-2) / math.log(4.16e-3 / 1.14e-2)
    assert best["volray_seconds"] == pytest.approx(0.116 * (0.220 / 0.116) ** w)
    assert best["volray_seconds"] < 0.2 < time_to_error([(r["time"]["median"], r["error"]["max_abs"])
                                                          for r in records[:4]], 4.88e-3)
