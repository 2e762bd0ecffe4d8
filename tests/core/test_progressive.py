"""Progressive refinement's level choice against a fake clock (pure)."""

import ast
from pathlib import Path

from volray.addon.core.progressive import LEVELS, Level, Refinement

ROOT = Path(__file__).resolve().parents[2]


def draw_chain(refinement, signature, budget, seconds_for, clock):
    """Redraw until refinement stops; each draw takes seconds_for(level). Returns the levels drawn."""
    drawn = []
    while True:
        level = refinement.level_for(signature, budget, clock[0])
        drawn.append(level)
        clock[0] += seconds_for(level)
        if not refinement.advance():
            return drawn


def test_without_a_learnt_cost_the_first_redraw_is_the_coarsest_and_refines_to_full():
    drawn = draw_chain(Refinement(), "view 1", 1 / 30, lambda level: 0.001, [0.0])
    assert drawn == list(LEVELS) and drawn[-1].final and drawn[0].work == 1 / 512


def test_the_learnt_full_frame_time_picks_the_finest_level_that_fits():
    refinement, clock = Refinement(), [0.0]
    full = 0.2  # a full-quality frame takes 200 ms; each level its share of the work
    draw_chain(refinement, "view 1", 1 / 30, lambda level: full * level.work, clock)
    assert abs(refinement.full_seconds - full) < 1e-9
    clock[0] += 5.0  # the user rests, then moves: the pause is not a measurement
    drawn = draw_chain(refinement, "view 2", 1 / 30, lambda level: full * level.work, clock)
    assert drawn[0] == Level(2, 2.0)  # 200 ms / 8 = 25 ms fits 33 ms; the full frame would not
    assert full * drawn[0].work <= full / 3  # the first redraw after a change: at most a third of a full frame
    assert abs(refinement.full_seconds - full) < 1e-9
    drawn = draw_chain(refinement, "view 3", 0.001, lambda level: full * level.work, clock)
    assert drawn[0] == LEVELS[0]  # nothing fits a 1 ms budget: the coarsest


def test_an_unchanged_view_draws_full_quality_at_once_and_a_change_restarts():
    refinement, clock = Refinement(), [0.0]
    draw_chain(refinement, "a", 1 / 30, lambda level: 0.01, clock)
    assert draw_chain(refinement, "a", 1 / 30, lambda level: 0.01, clock) == [LEVELS[-1]]
    assert draw_chain(refinement, "b", 1 / 30, lambda level: 0.01, clock)[0] != LEVELS[-1]


def test_level_sizes_cover_the_region():
    assert Level(4, 4.0).size(1280, 720) == (320, 180) and Level(4, 4.0).size(5, 3) == (2, 1)
    assert Level(1, 1.0).size(1280, 720) == (1280, 720)


def test_only_the_read_back_module_reads_pixels_back():
    """Viewport paths must stay on the GPU: every read_color / read_depth call lives in addon/render/readback.py
    (the GPU tests make those two raise while the viewport draws)."""
    offenders = []
    for path in sorted((ROOT / "addon").rglob("*.py")) + sorted((ROOT / "operators").rglob("*.py")):
        if path.name == "readback.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("read_color", "read_depth") \
                    and isinstance(node.ctx, ast.Load) and not (isinstance(node.value, ast.Name)
                                                               and node.value.id in ("readback",)):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, offenders
