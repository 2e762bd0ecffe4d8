"""choose_quality against synthetic renderers whose error law is known: e(s) = C s^p per pixel."""

from types import SimpleNamespace

import numpy as np
import pytest

from volray.addon.core.quality import (
    EARLY_TERMINATION_SHARE,
    QualitySetting,
    choose_quality,
    early_termination_for,
    probe_size,
)

EXACT = np.linspace(0.0, 1.0, 4 * 8 * 8).reshape(8, 8, 4)
PATTERN = np.sin(np.arange(EXACT.size)).reshape(EXACT.shape)  # a sign and size per pixel, max |.| about 1


def law(c_plain, p_plain, c_pre, p_pre, cost_pre=4.0, floor=0.0):
    """A renderer with error C s^p * PATTERN (+ a floor that no step removes) and a time of cost / step."""
    calls = []

    def probe(setting: QualitySetting):
        c, p, cost = (c_pre, p_pre, cost_pre) if setting.preintegrated else (c_plain, p_plain, 1.0)
        s = setting.step_voxels
        calls.append(setting)
        color = EXACT + c * s**p * PATTERN + floor * np.cos(np.arange(EXACT.size) * 7.0 / s).reshape(EXACT.shape)
        return SimpleNamespace(color=color, seconds=cost / s, samples=int(100 / s))

    def true_error(setting):
        c, p = (c_pre, p_pre) if setting.preintegrated else (c_plain, p_plain)
        return c * setting.step_voxels**p * np.abs(PATTERN).max() + (1.0 - setting.early_termination)

    return probe, true_error, calls


@pytest.mark.parametrize("target", [1 / 255, 1e-3, 1e-4])
@pytest.mark.parametrize("order", [1.0, 2.0])
def test_the_chosen_step_meets_the_target_and_is_not_much_finer_than_needed(target, order):
    probe, true_error, _calls = law(0.01, order, 0.01, order, cost_pre=4.0)
    choice = choose_quality(probe, target, methods=(False,))
    assert choice.certified
    assert true_error(choice.setting) <= target
    assert choice.estimate >= 0.9 * true_error(choice.setting)  # the estimate is not optimistic
    # the largest step that meets the target, early termination's bias taken out
    needed = ((target - (1 - choice.setting.early_termination)) / (0.01 * np.abs(PATTERN).max())) ** (1 / order)
    assert choice.setting.step_voxels >= 0.5 * needed  # at most ~2x the work of the best step
    assert abs(choice.order - order) < 0.05


def test_the_cheaper_method_wins_when_both_meet_the_target():
    # pre-integration 100x more accurate at the same step but 4x dearer per step: it needs 10x coarser steps
    probe, true_error, _calls = law(0.01, 2.0, 1e-4, 2.0, cost_pre=4.0)
    choice = choose_quality(probe, 1e-3)
    assert choice.setting.preintegrated and choice.certified and true_error(choice.setting) <= 1e-3
    # ... and plain wins when pre-integration buys little
    probe, true_error, _calls = law(0.01, 2.0, 0.008, 2.0, cost_pre=4.0)
    choice = choose_quality(probe, 1e-3)
    assert not choice.setting.preintegrated and choice.certified


def test_an_unreachable_target_is_reported_not_met():
    probe, _true_error, _calls = law(0.01, 2.0, 0.01, 2.0, floor=3e-4)
    choice = choose_quality(probe, 1e-4, methods=(False,), min_step=0.01)
    assert not choice.certified and choice.estimate > 1e-4
    assert "NOT met" in choice.describe()


def test_a_step_that_changes_nothing_takes_the_coarsest_start():
    probe, _true_error, calls = law(0.0, 2.0, 0.0, 2.0)
    choice = choose_quality(probe, 1e-3, methods=(False,))
    assert choice.certified and choice.setting.step_voxels == 2.0 and len(calls) == 2 + 2  # the filter check, two steps


def test_stats_and_bad_targets():
    probe, _true_error, _calls = law(0.01, 2.0, 0.01, 2.0)
    stats = choose_quality(probe, 1e-3, methods=(False,)).as_stats()
    assert stats["max_error_target"] == 1e-3 and stats["max_error_method"] == "plain"
    assert stats["max_error_estimate"] <= 1e-3 and stats["max_error_probes"] >= 3
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="positive"):
            choose_quality(probe, bad)
    assert early_termination_for(1 / 255) == pytest.approx(1 - EARLY_TERMINATION_SHARE / 255)
    assert probe_size(1920, 1080) == (480, 270)


def test_the_frame_certificate_catches_pixels_the_probes_do_not_see():
    """The probes see a third of the worst error (it sits between them); the full frame's check refines the step."""
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.01 / 3, 2.0, 0.01 / 3, 2.0)
    full, true_error, _calls = law(0.01, 2.0, 0.01, 2.0)
    choice = choose_quality(probe, 1e-3, methods=(False,))
    assert true_error(choice.setting) > 1e-3  # the probes alone would miss the target
    result, certified = certify_frame(full, choice)
    assert certified.certified and certified.estimate <= 1e-3
    assert true_error(certified.setting) <= 1e-3
    assert certified.estimate >= 0.9 * true_error(certified.setting)
    assert np.abs(result.color - EXACT).max() <= 1e-3
    assert certified.check_seconds > 0


def test_a_frame_that_cannot_meet_the_target_is_not_certified():
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.001, 2.0, 0.001, 2.0)
    full, _true_error, _calls = law(1.0, 1.0, 1.0, 1.0)  # the full frame is far worse than the probes say
    choice = choose_quality(probe, 1e-3, methods=(False,))
    _result, certified = certify_frame(full, choice, max_retries=1)
    assert not certified.certified and "over the target" in certified.note


def test_a_method_with_a_bias_the_step_does_not_remove_is_not_trusted():
    """Pre-integration here converges fast but to an image off by 0.01 everywhere (a table artefact): the two
    methods' finest probes disagree, so plain is chosen and the note says why."""
    plain, _true_error, _calls = law(0.01, 2.0, 0.01, 2.0)

    def probe(setting):
        result = plain(setting)
        if setting.preintegrated:
            result.color = EXACT + 1e-6 * setting.step_voxels**2 * PATTERN + 0.01
            result.seconds /= 100.0  # and it looks far cheaper
        return result

    choice = choose_quality(probe, 1e-3)
    assert not choice.setting.preintegrated and "disagree" in choice.note and choice.certified


def test_the_certificate_never_goes_below_the_smallest_step():
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.001, 2.0, 0.001, 2.0)
    full, _true_error, calls = law(1.0, 1.0, 1.0, 1.0)
    choice = choose_quality(probe, 1e-3, methods=(False,))
    _result, certified = certify_frame(full, choice, max_retries=5, min_step=0.05)
    assert all(setting.step_voxels >= 0.05 for setting in calls) and not certified.certified


def test_a_hardware_filter_bias_switches_to_the_exact_filter():
    """The hardware filter's image is off by 0.004 at every step (8-bit sub-texel weights): exact filtering."""
    plain, true_error, calls = law(0.01, 2.0, 0.01, 2.0)

    def probe(setting):
        result = plain(setting)
        if not setting.exact_filter:
            result.color = result.color + 0.004
        return result

    choice = choose_quality(probe, 1e-3)
    assert choice.setting.exact_filter and "exact filtering" in choice.note and choice.certified
    assert all(setting.exact_filter for setting in calls[2:])  # every probe after the check
    assert true_error(choice.setting) <= 1e-3
    unbiased = choose_quality(law(0.01, 2.0, 0.01, 2.0)[0], 1e-3)
    assert not unbiased.setting.exact_filter and not unbiased.note


def test_disagreeing_methods_without_a_converged_plain_are_never_certified():
    from volray.addon.core.quality import certify_frame

    plain, _true_error, _calls = law(0.01, 2.0, 0.01, 2.0, floor=1e-3)  # plain never settles below its floor

    def probe(setting):
        result = plain(setting)
        if setting.preintegrated:  # converges smoothly, to an image 0.01 off
            result.color = EXACT + 1e-4 * setting.step_voxels**2 * PATTERN + 0.01
        return result

    choice = choose_quality(probe, 1e-3, min_step=0.01)
    assert not choice.certified and not choice.trusted and "neither can be trusted" in choice.note
    _result, final = certify_frame(probe, choice)
    assert not final.certified  # the full frame's small step estimate does not make it trusted


def test_the_certificate_refines_the_step_by_what_the_estimate_asks_not_by_half():
    """The full frame is 1.5x worse than the probes: a step 0.8x the probes' choice meets the target. Halving it
    (what the certificate did) would take 2x the samples needed; the refined step is within 0.7x of the largest
    step that meets the target, and the estimate still compares frames 2x apart."""
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.01 / 1.5, 2.0, 0.01 / 1.5, 2.0)
    full, true_error, calls = law(0.01, 2.0, 0.01, 2.0)
    choice = choose_quality(probe, 1e-3, methods=(False,))
    assert true_error(choice.setting) > 1e-3
    _result, certified = certify_frame(full, choice)
    bias = 1 - choice.setting.early_termination
    needed = ((1e-3 - bias) / (0.01 * np.abs(PATTERN).max())) ** 0.5
    assert certified.certified and true_error(certified.setting) <= 1e-3
    assert certified.setting.step_voxels >= 0.7 * needed
    assert certified.setting.step_voxels > 0.5 * choice.setting.step_voxels
    assert certified.estimate >= 0.9 * true_error(certified.setting)
    final = certified.setting.step_voxels
    assert any(abs(s.step_voxels - 2 * final) < 1e-12 for s in calls)  # its pair: the frame at twice its step


def test_an_erratic_coarser_frame_does_not_refine_a_frame_that_meets_the_target():
    """The frame at twice the chosen step has a worst pixel far off the law (a step where a ray's samples fall
    badly: the smoke at 128 x 128 was 4.0e-3 off at step 0.80 but 2.9e-3 at 0.90), so the pair s, 2 s over-estimates
    the frame's error. The frame at s / 2 measures the frame's own error, which meets the target: no refinement,
    and the estimate is still not optimistic."""
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.01, 2.0, 0.01, 2.0)
    law_frame, true_error, calls = law(0.01, 2.0, 0.01, 2.0)
    erratic = np.zeros(EXACT.shape)
    erratic[3, 5, 0] = 0.02

    def full(setting):
        result = law_frame(setting)
        if setting.step_voxels > 0.45:  # only the coarser frames of the pairs
            result.color = result.color + erratic
        return result

    choice = choose_quality(probe, 1e-3, methods=(False,))
    assert 2 * choice.setting.step_voxels > 0.45 >= choice.setting.step_voxels
    _result, certified = certify_frame(full, choice)
    assert certified.certified and certified.setting.step_voxels == choice.setting.step_voxels
    assert true_error(certified.setting) <= certified.estimate <= 1e-3
    assert any(abs(s.step_voxels - 0.5 * choice.setting.step_voxels) < 1e-12 for s in calls)
    # without the erratic pixel the pair s, 2 s certifies it alone: the frame at s / 2 is not drawn
    calls.clear()
    _result, plain = certify_frame(law_frame, choice)
    assert plain.certified and min(s.step_voxels for s in calls) == choice.setting.step_voxels


def test_a_refinement_aims_by_what_both_pairs_agree_on_not_by_either_pairs_erratic_pixels():
    """The frame misses the target; its coarser frame (2 s) is erratic at one pixel and its finer frame (s / 2) at
    another (a sample crossing a sharp TF peak: on the sharp TF at 128 x 128 the finer pair alone estimated 1.46x
    the frame's error, and the step it asked for was 0.72x the largest that met the target). Aimed by the smaller of
    the two pairs' estimates per pixel, the refined step is within 0.8x of the one needed; the refined frame is
    still certified by its own pairs, and meets the target."""
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.01 / 1.5, 2.0, 0.01 / 1.5, 2.0)
    law_frame, true_error, calls = law(0.01, 2.0, 0.01, 2.0)
    choice = choose_quality(probe, 1e-3, methods=(False,))
    chosen = choice.setting.step_voxels
    assert true_error(choice.setting) > 1e-3

    def full(setting):
        result = law_frame(setting)
        s = setting.step_voxels
        if abs(s - 2 * chosen) < 1e-9 or abs(s - 0.5 * chosen) < 1e-9:
            erratic = np.zeros(EXACT.shape)
            erratic[(1, 1, 0) if s > chosen else (6, 2, 1)] = 2e-3
            result.color = result.color + erratic
        return result

    _result, certified = certify_frame(full, choice)
    bias = 1 - choice.setting.early_termination
    needed = ((1e-3 - bias) / (0.01 * np.abs(PATTERN).max())) ** 0.5
    assert certified.certified and true_error(certified.setting) <= 1e-3
    assert certified.setting.step_voxels >= 0.8 * needed
    assert any(abs(s.step_voxels - 0.5 * chosen) < 1e-12 for s in calls)  # the frame's own pair was drawn


def test_the_certificate_is_not_optimistic_where_the_order_still_rises_at_the_probes_finest_steps():
    """Error C s^3 / (s + 0.3): order 2 at coarse steps rising to 3 at fine ones (pre-integration on the CT
    phantom: 1.6 at steps 1 to 1/2, 2.1 at 1/2 to 1/4). The frame's pair s, 2 s lies above the probes' finest
    pair, where the order is lower: with the finest order the estimate was below the true error (the CT phantom
    at 1e-3: 8.6e-4 estimated, 1.17e-3 measured); the lower of the last two keeps it above."""
    from volray.addon.core.quality import certify_frame

    def make(scale):
        calls = []

        def render(setting):
            s = setting.step_voxels
            calls.append(setting)
            color = EXACT + scale * 0.05 * s**3 / (s + 0.3) * PATTERN
            return SimpleNamespace(color=color, seconds=1.0 / s, samples=int(100 / s))

        return render, calls

    def true_error(setting, scale):
        s = setting.step_voxels
        return scale * 0.05 * s**3 / (s + 0.3) * np.abs(PATTERN).max() + (1.0 - setting.early_termination)

    for target in (1 / 255, 1e-3, 3e-4):
        probe, _calls = make(1.0 / 1.6)  # the frame's worst pixel is worse than the probes'
        full, _calls = make(1.0)
        choice = choose_quality(probe, target, methods=(False,))
        assert choice.certify_order < choice.order
        _result, certified = certify_frame(full, choice)
        assert certified.certified and true_error(certified.setting, 1.0) <= target
        assert certified.estimate >= true_error(certified.setting, 1.0)


@pytest.mark.parametrize("skip_cost", [0.7, 1.4])
def test_the_certificate_keeps_skipping_only_where_it_is_faster(skip_cost):
    """Skipping changes no pixel; on a dense volume it only costs. ``check_skipping`` times the frame at twice the
    step both ways and keeps the faster; without it the setting's own is kept."""
    from volray.addon.core.quality import certify_frame

    probe, true_error, _calls = law(0.01, 2.0, 0.01, 2.0)
    full, _true_error, calls = law(0.01, 2.0, 0.01, 2.0)

    def render(setting):
        result = full(setting)
        result.seconds *= skip_cost if setting.skipping else 1.0
        return result

    choice = choose_quality(probe, 1e-3, methods=(False,))
    assert choice.setting.skipping
    result, certified = certify_frame(render, choice, check_skipping=True)
    assert certified.setting.skipping == (skip_cost < 1.0) and certified.certified
    assert true_error(certified.setting) <= 1e-3
    assert {s.skipping for s in calls} == {True, False}
    assert ("no skipping" in certified.setting.describe()) == (skip_cost > 1.0)
    _result, kept = certify_frame(render, choice)
    assert kept.setting.skipping


@pytest.mark.parametrize("full_cost_pre", [2.0, 12.0])
def test_the_full_frames_not_the_probes_pick_the_method(full_cost_pre):
    """Both methods meet the target on the probes, where pre-integration looks 4x dearer a step and so cheaper at
    its 10x coarser step. The full frame's cost per step is what counts (the probes are one small tile: their time
    per sample need not be the frame's): at 12x plain's it loses, at 2x it still wins. Either way the certified
    method meets the target."""
    from volray.addon.core.quality import certify_frame

    probe, _true_error, _calls = law(0.01, 2.0, 1e-4, 2.0, cost_pre=4.0)
    full, true_error, calls = law(0.01, 2.0, 1e-4, 2.0, cost_pre=full_cost_pre)
    choice = choose_quality(probe, 1e-3)
    assert choice.setting.preintegrated and [a.setting.preintegrated for a in choice.alternatives] == [False]
    _result, certified = certify_frame(full, choice)
    assert certified.setting.preintegrated == (full_cost_pre < 10.0)
    assert certified.certified and true_error(certified.setting) <= certified.estimate <= 1e-3
    assert not certified.alternatives and certified.probes == choice.probes
    assert ("full frames picked plain" in certified.note) == (full_cost_pre > 10.0)
    assert {s.preintegrated for s in calls} == {True, False}  # both were timed on full frames


def test_a_clear_margin_on_the_probes_is_trusted_without_timing_full_frames():
    """Pre-integration 100x more accurate at plain's cost a step: it takes the start step, 2, where plain sampling
    needs 0.28, 7x cheaper on the probes, past ``METHOD_TIME_AMBIGUITY``; the certificate draws only the chosen
    method. (At 4x plain's cost a step it is 1.8x cheaper, within it: the test above.)"""
    from volray.addon.core.quality import METHOD_TIME_AMBIGUITY, certify_frame

    probe, _true_error, _calls = law(0.01, 2.0, 1e-4, 2.0, cost_pre=1.0)
    choice = choose_quality(probe, 1e-3)
    assert choice.setting.preintegrated and not choice.alternatives and METHOD_TIME_AMBIGUITY < 7.0
    full, _true_error, calls = law(0.01, 2.0, 1e-4, 2.0, cost_pre=1.0)
    _result, certified = certify_frame(full, choice)
    assert certified.certified and {s.preintegrated for s in calls} == {True}
