"""The shader ablations of tools/bench/shader_ablation.py still take out what they name."""

import pytest

from tools.bench.shader_ablation import ABLATIONS, ablated_copy


@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_each_ablation_changes_the_shaders_it_names(tmp_path, name):
    copy = ablated_copy(name, tmp_path)
    for filename, text, replacement in ABLATIONS[name][1]:
        content = (copy / filename).read_text(encoding="utf-8")
        assert text not in content and replacement in content


def test_an_ablation_whose_text_is_gone_is_an_error(tmp_path):
    source = tmp_path / "shaders"
    source.mkdir()
    for filename in {f for _name, (_what, edits) in ABLATIONS.items() for f, _t, _r in edits}:
        (source / filename).write_text("/* rewritten */\n", encoding="utf-8")
    with pytest.raises(ValueError, match="update tools/bench/shader_ablation.py"):
        ablated_copy("no_lut", tmp_path / "out", source)
