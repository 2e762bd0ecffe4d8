"""The one table of choices: every list the UI, the batch command, the readers and the shaders offer comes from it."""

import doctest

import pytest

from volray import gpu_shaders
from volray.addon.batch.args import build_parser
from volray.addon.core import choices, reference, transfer_function
from volray.addon.io import binary, sequence, sequence_frames


def test_doctests():
    result = doctest.testmod(choices)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("table", [choices.RENDER_MODES, choices.TF_PRESETS, choices.DTYPES, choices.BYTE_ORDERS,
                                   choices.NONFINITE_FILLS, choices.FRAME_MODES, choices.REF_UNITS,
                                   choices.WINDOW_MODES, choices.AUTO_WINDOWS, choices.ENGINES,
                                   choices.EVALUATIONS])
def test_identifiers_are_unique_and_described(table):
    assert len(set(choices.ids(table))) == len(table)
    assert all(c.label and c.description for c in table)


def test_every_consumer_offers_exactly_the_table():
    modes = choices.ids(choices.RENDER_MODES)
    assert reference.KNOWN_MODES == modes
    assert set(modes) <= set(gpu_shaders.MODES) and set(gpu_shaders.MODES) - set(modes) == {"fetch_only"}
    assert tuple(transfer_function.PRESETS) == choices.ids(choices.TF_PRESETS)
    assert tuple(binary.CANONICAL_DTYPES) == choices.ids(choices.DTYPES)
    assert sequence.FRAME_MODES == choices.ids(choices.FRAME_MODES)
    assert sequence_frames.FRAME_MODES == choices.ids(choices.OBJECT_FRAME_MODES)
    actions = {a.dest: a for a in build_parser()._actions}
    assert tuple(actions["mode"].choices) == modes
    assert tuple(actions["engine"].choices) == choices.ids(choices.ENGINES)
    assert tuple(actions["byte_order"].choices) == choices.ids(choices.BYTE_ORDERS)
    assert tuple(actions["evaluation"].choices) == choices.ids(choices.EVALUATIONS)
    assert gpu_shaders.CELL_MODES == choices.EVALUATED_MODES
    assert all("sampled" in gpu_shaders.MODE_FEATURES[m] for m in choices.EVALUATED_MODES)


def test_every_render_mode_has_a_march_shader():
    for mode in choices.RENDER_MODES:
        assert (gpu_shaders._DIR / mode.march).is_file(), mode


def test_unknown_choice_names_the_known_ones():
    with pytest.raises(ValueError, match="known: u8, i8, u16"):
        choices.by_id(choices.DTYPES, "complex64")
