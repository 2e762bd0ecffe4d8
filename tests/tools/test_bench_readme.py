"""The README's benchmark headline block is generated from docs/bench/results.json (tools/bench/claims.py)."""

import json
from pathlib import Path

import pytest

from tools.bench import claims, report

ROOT = Path(__file__).resolve().parents[2]


def _block(text: str) -> list:
    start = text.index(report.README_START)
    start = text.index("\n", start) + 1
    return text[start:text.index(report.README_END)].rstrip("\n").split("\n")


def test_readme_headline_block_is_rendered_from_the_committed_results():
    results = json.loads((ROOT / "docs" / "bench" / report.RUN_RESULTS).read_text(encoding="utf-8"))
    assert _block((ROOT / "README.md").read_text(encoding="utf-8")) == claims.readme_block_lines(results)


def test_committed_results_come_with_the_files_the_block_cites():
    text = "\n".join(_block((ROOT / "README.md").read_text(encoding="utf-8")))
    for name in ("results.json", "report.md", "machine.json"):
        assert (ROOT / "docs" / "bench" / name).exists()
    for cited in [part.split(")")[0] for part in text.split("](")[1:]]:
        assert (ROOT / cited).exists(), cited


def _rec(renderer, scene, t, e, method="m", frame=None, **extra):
    r = {"renderer": renderer, "scene": scene, "method": method, "family": method, "width": 8, "height": 8,
         "settings": {"step_voxels": 1.0}, "step_voxels": 1.0, "time": {"median": t},
         "frame_time": {"median": frame if frame is not None else 2 * t},
         "error": {"max_abs": e, "rmse": e / 10, "p99": e / 2}}
    r.update(extra)
    return r


def tiny_results():
    recs = [_rec("volray", "box", 0.1, 1e-2), _rec("volray", "box", 0.4, 1e-4),
            _rec("vtk", "box", 0.9, 1e-3, method="vtk", floor={"max_abs": 1e-3, "rmse": 1e-4, "p99": 5e-4,
                                                               "kind": "256-level read-back"})]
    return {"generated": "now", "wall_seconds": 60.0, "records": recs,
            "machine": {"summary": "test machine", "loadavg_start": [1.0], "loadavg_end": [2.0]},
            "config": {"quick": True, "width": 8, "sizes": [8], "command": "./volray bench --quick"},
            "scenes": {"box": {"reference_vs_closed_form": 1e-9}}}


def test_block_numbers_follow_the_results():
    lines = claims.readme_block_lines(report.roundtrip(tiny_results()), json_path="x.json")
    text = "\n".join(lines)
    assert "`x.json`" in text and "test machine" in text
    # validation: error 1e-3 against a floor of 1e-3 (max) and 1e-4 (RMSE): ratios 1.00 and 1.00, within 2x
    assert "| box | 8 | vtk | vtk:  | 1.00e-03 | 1.00e-03 | 1.00 | 1.00e-04 | 1.00e-04 | 1.00 | yes |" in text
    # equal max error 1e-3: VolRay half way (log-log) from 0.1 s @ 1e-2 to 0.4 s @ 1e-4, i.e. 0.2 s
    row = next(r for r in claims.equal_scope_rows(tiny_results()) if r["metric"] == "max_abs")
    assert row["time"]["volray_seconds"] == pytest.approx(0.2)
    assert row["time"]["speedup"] == pytest.approx(4.5)
    assert row["frame_time"]["speedup"] == pytest.approx(4.5)


def test_validation_flags_a_setup_far_off_its_floor():
    results = tiny_results()
    results["records"][2]["error"] = {"max_abs": 5e-3, "rmse": 1e-4, "p99": 1e-3}
    (row,) = claims.best_validation(results)
    assert not row["within"] and row["worst"] == pytest.approx(5.0)


def test_update_readme_writes_the_block_and_publishes_the_run(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- bench-headline:start (x) -->\nold\n<!-- bench-headline:end -->\noutro\n")
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "report.md").write_text("# report\n![p](pareto_box.png)\n")
    (tmp_path / "plots" / "stale.png").write_bytes(b"png")
    (tmp_path / "plots" / "pareto_box.png").write_bytes(b"png")
    report.update_readme(tiny_results(), readme, tmp_path / "plots", tmp_path / "docs")
    text = readme.read_text()
    assert "old" not in text and text.endswith("<!-- bench-headline:end -->\noutro\n")
    stored = json.loads((tmp_path / "docs" / "bench" / "results.json").read_text())
    assert _block(text) == claims.readme_block_lines(stored)
    assert (tmp_path / "docs" / "bench" / "pareto_box.png").exists()
    assert (tmp_path / "docs" / "bench" / "machine.json").exists()
    assert not (tmp_path / "docs" / "bench" / "stale.png").exists()  # only the plots report.md cites


def _paired(method, step, seconds, samples, fetch_seconds, fetch_samples):
    return _rec("volray", "smoke", seconds, 1e-3, method=method, step_voxels=step, samples=samples,
                samples_per_second=samples / seconds, settings={"early_termination": 0.99},
                fetch_pair=None if fetch_seconds is None else {"time": {"median": fetch_seconds},
                                                               "samples": fetch_samples})


def test_throughput_and_skipping_compare_frames_with_the_fetch_only_frames_beside_them():
    """The machine slowed 2x between the fetch-only sweep and the composite one: against the sweep the share reads
    half of what it is; against the fetch-only frames drawn beside each frame it is the true 0.5. The skipping
    speed-up likewise removes the drift between the plain and the skipping sweeps."""
    results = {"scenes": {"smoke": {}}, "config": {"default_early_termination": 0.99, "width": 8, "sizes": [8]},
               "records": [_paired("fetch_only", 1.0, 1.0, 100, None, None),  # the sweep's: 100 samples/s
                           _paired("extinction", 1.0, 4.0, 100, 2.0, 100),  # slowed 2x, as its fetch pair
                           _paired("extinction+skip", 1.0, 0.5, 25, 0.25, 100)]}  # drawn when 4x faster again
    rows = {r["method"]: r for r in report.fetch_share_rows(results)}
    assert rows["extinction"]["fetch_share"] == pytest.approx(0.5)
    assert rows["extinction"]["fetch_samples_per_second"] == pytest.approx(50.0)
    assert rows["extinction+skip"]["fetch_share"] == pytest.approx(0.125)
    # plain 4.0 s over its fetch 2.0 s, skipping 0.5 s over 0.25 s: the same relative time, 1x (not 8x raw)
    assert claims.skipping_speedup(results, scene="smoke")["extinction"]["time"] == pytest.approx(1.0)
    # a run without pairs keeps the sweep's fetch-only rate
    for r in results["records"]:
        r["fetch_pair"] = None
    rows = {r["method"]: r for r in report.fetch_share_rows(results)}
    assert rows["extinction"]["fetch_share"] == pytest.approx(0.25)
