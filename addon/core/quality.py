"""Error-bounded quality: the cheapest march whose max error is at most a target the user sets (pure numpy).

The renderer's error at step ``s`` behaves as ``e(s) = C s^p``: ``p`` is about 2 for midpoint sampling and
pre-integration on smooth data, 1 where a segment straddles a jump of the TF or of the data. ``choose_quality``
renders *probes* (the same camera on a coarser pixel lattice) at halving steps, one method at a time, and
estimates from each pair of successive images

    d(s) = max |I(s) - I(s/2)|,    p = log2(d(s) / d(s/2)),    e(s) = d(s) / (1 - 2^-p)    (Richardson),

the order from two differences (assumed 1, the pessimistic value, until two are known). It takes the largest
step the fitted law allows for ``safety * target``. Of the methods, the one whose probes predict the least time at
its step is proposed (time per sample measured on the probes, in this run: llvmpipe and a GPU rank them
differently), and ``certify_frame`` times the full frames of the methods that met the target where the probes
predict times within ``METHOD_TIME_AMBIGUITY`` of each other, and certifies the fastest; where both cost about the
same, two runs may choose differently (the choice is recorded). Early
termination is set to ``1 - target / 50`` (its bias bound: a fiftieth of the target, see
``EARLY_TERMINATION_SHARE``).

The probes cannot see the pixels between them (the worst pixels sit on silhouettes and edges, measured up to 2.5x
the probes' maximum), so ``certify_frame`` certifies the frame itself a posteriori: the full image at ``s*`` against
the full image at ``2 s*`` (half the cost), ``e(s*) = max |I(s*) - I(2 s*)| / (2^p - 1)`` over every pixel, and a
finer step where that is over the target. The benchmark measures the full images against the float64 reference
(``tools/bench``; docs/DECISIONS.md). Nothing here draws: the caller's ``probe`` and ``render`` do.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["QualitySetting", "QualityChoice", "certify_frame", "choose_quality", "probe_size",
           "early_termination_for"]

#: Share of the target left to early termination's bias (the rest goes to the step and to the probes' blind spots).
#: Small, because a tighter threshold costs little: a ray stops where its transmittance falls below the bias bound,
#: so dividing the bound by k lets it march on for ln(k) more optical depths, usually a few segments into an opaque
#: surface, while the step error's budget buys steps only as its 1/p-th power (p 1.3 to 2): docs/DECISIONS.md.
EARLY_TERMINATION_SHARE = 0.02
#: Methods whose probes predict times within this factor of the fastest's are timed on full frames before the
#: certificate keeps one (``certify_frame``); a clearer margin is trusted. The probes were 1.7x off on the sharp TF
#: at 128 x 128 (pre-integration predicted cheaper, plain sampling faster on the frame).
METHOD_TIME_AMBIGUITY = 2.0
#: Observed orders are clipped to this range: below it the images stopped converging (a float32 or storage floor),
#: above it two differences happened to be near zero.
ORDER_RANGE = (0.5, 3.0)


@dataclass(frozen=True)
class QualitySetting:
    """One way to march: the step in voxels, plain or pre-integrated compositing, the early-termination opacity,
    whether the trilinear filter is the exact float32 one (``exact_filter``) instead of the hardware's, and whether
    empty space is skipped (``skipping``: it changes no pixel, only the time; a renderer without it ignores it)."""

    step_voxels: float
    preintegrated: bool
    early_termination: float
    exact_filter: bool = False
    skipping: bool = True

    @property
    def method(self) -> str:
        return "pre-integrated" if self.preintegrated else "plain"

    def describe(self) -> str:
        return (f"{self.method}, step {self.step_voxels:.4g} voxel, early termination {self.early_termination:.6g}"
                + (", exact filtering" if self.exact_filter else "") + ("" if self.skipping else ", no skipping"))


@dataclass
class QualityChoice:
    """What ``choose_quality`` picked, with its error estimate and every probe it rendered."""

    target: float
    setting: QualitySetting
    estimate: float  # estimated max error of ``setting`` (step error on the probes plus early termination's bound)
    certified: bool  # estimate <= target, and nothing found that the estimate cannot see (``trusted``)
    order: float  # observed convergence order of the chosen method
    probes: list = field(default_factory=list)  # dicts: method, step_voxels, seconds, samples, difference
    search_seconds: float = 0.0  # the probes (wall clock)
    check_seconds: float = 0.0  # the full frames drawn to certify the chosen one, beside it (ray casting)
    note: str = ""
    trusted: bool = True  # False: the probes showed a bias no step estimate sees (the methods disagree)
    certify_order: float = None  # the order the frame's certificate uses: the lower of the last two observed
    alternatives: list = field(default_factory=list)  # the other methods' choices that met the budget on the probes

    def describe(self) -> str:
        verdict = "certified" if self.certified else "NOT met"
        return (f"max error {self.target:.3g} {verdict}: estimate {self.estimate:.3g} with {self.setting.describe()} "
                f"(order {self.order:.2f}, {len(self.probes)} probes)"
                + (f"; {self.note}" if self.note else ""))

    def as_stats(self) -> dict:
        """Flat values for the render stats and the EXR metadata."""
        return {"max_error_target": self.target, "max_error_estimate": self.estimate,
                "max_error_certified": self.certified, "max_error_order": self.order,
                "max_error_method": self.setting.method, "max_error_step_voxels": self.setting.step_voxels,
                "max_error_early_termination": self.setting.early_termination,
                "max_error_exact_filter": self.setting.exact_filter, "max_error_skipping": self.setting.skipping,
                "max_error_probes": len(self.probes), "max_error_search_seconds": self.search_seconds,
                "max_error_check_seconds": self.check_seconds,
                "max_error_summary": self.describe()}


def early_termination_for(target: float) -> float:
    """The early-termination opacity whose bias bound (``1 - A``) is the target's share; 1 (off) for tiny targets.

    >>> early_termination_for(1e-3)
    0.99998
    """
    return round(min(1.0, 1.0 - EARLY_TERMINATION_SHARE * float(target)), 12)


def probe_size(width: int, height: int, stride: int = 4, minimum: int = 32) -> tuple:
    """Probe lattice of a ``width x height`` frame: every ``stride``-th pixel, at least ``minimum`` per side.

    >>> probe_size(512, 512), probe_size(64, 48), probe_size(20, 10)
    ((128, 128), (32, 32), (20, 10))
    """
    def side(n):
        return min(n, max(minimum, int(math.ceil(n / stride))))

    return side(int(width)), side(int(height))


def _max_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)))) if a.size else 0.0


def _order(diffs: list) -> float:
    """Observed order from the last two differences; 1 (pessimistic) with fewer, or where they vanish."""
    if len(diffs) < 2 or diffs[-1] <= 0.0 or diffs[-2] <= 0.0:
        return 1.0
    low, high = ORDER_RANGE
    return float(np.clip(math.log2(diffs[-2] / diffs[-1]), low, high))


def _error_at(difference: float, order: float) -> float:
    """Richardson: the error of the coarser image of a pair whose steps differ by 2."""
    return difference / (1.0 - 2.0 ** -order)


@dataclass
class _Search:
    """The probes of one method: steps halving from the start, each image kept for the certification."""

    preintegrated: bool
    steps: list = field(default_factory=list)
    images: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    seconds: list = field(default_factory=list)
    diffs: list = field(default_factory=list)  # diffs[k] = max |I(steps[k]) - I(steps[k + 1])|


def _run_probe(probe, setting, log):
    start = time.perf_counter()
    result = probe(setting)
    seconds = float(getattr(result, "seconds", 0.0) or (time.perf_counter() - start))
    entry = {"method": setting.method, "step_voxels": setting.step_voxels, "seconds": seconds,
             "samples": int(getattr(result, "samples", 0))}
    log.append(entry)
    return np.asarray(result.color), entry


def _search_method(probe, preintegrated, target_step_error, start_step, min_step, early_termination, max_probes,
                   log, exact_filter=False) -> tuple:
    """Halve the step until the fitted error law gives a step for ``target_step_error``; returns (search, step,
    order), step None where the method cannot reach it above ``min_step`` within ``max_probes``."""
    search = _Search(preintegrated)
    step = start_step
    while len(search.steps) < max_probes and step >= min_step * (1 - 1e-9):
        image, entry = _run_probe(probe, QualitySetting(step, preintegrated, early_termination, exact_filter), log)
        if search.images:
            search.diffs.append(_max_diff(search.images[-1], image))
            entry["difference"] = search.diffs[-1]
        search.steps.append(step)
        search.images.append(image)
        search.samples.append(entry["samples"])
        search.seconds.append(entry["seconds"])
        if len(search.diffs) >= 2 or (search.diffs and search.diffs[-1] == 0.0):
            order = _order(search.diffs)
            error = _error_at(search.diffs[-1], order)  # of the image at steps[-2]
            if error <= target_step_error:
                if error == 0.0:  # the step changes nothing (exact per-cell modes, empty views)
                    return search, search.steps[0], order
                # C s^p = error at steps[-2]: the largest step inside the budget, no coarser than the start
                allowed = search.steps[-2] * (target_step_error / error) ** (1.0 / order)
                return search, float(min(allowed, start_step)), order
        step = step / 2.0
    return search, None, _order(search.diffs)


def _predicted_seconds(search: _Search, step: float) -> float:
    """Ray-casting time of a probe at ``step``: the method's measured time per sample (its first probe left out: it
    may include a compile or an upload) times the samples, which scale as 1 / step."""
    seconds, samples = search.seconds[1:] or search.seconds, search.samples[1:] or search.samples
    per_sample = sum(seconds) / max(sum(samples), 1)
    return per_sample * search.samples[-1] * search.steps[-1] / step


def choose_quality(probe, target: float, *, methods=(False, True), start_step: float = 2.0,
                   min_step: float = 0.001, safety: float = 0.8, max_probes: int = 12,
                   check_filter: bool = True) -> QualityChoice:
    """The cheapest of ``methods`` (``preintegrated`` flags) whose fitted error law meets ``target`` on the probes.

    Parameters
    ----------
    probe : callable
        ``probe(QualitySetting) -> result`` with ``.color`` (an RGBA array, the same pixels every call),
        ``.seconds`` (ray-casting time) and ``.samples``: a render of the frame's probe lattice.
    target : float
        Max abs error of linear premultiplied RGBA, > 0.
    safety : float
        Share of the target given to the step error on the probes (the rest covers early termination,
        ``EARLY_TERMINATION_SHARE``, and the pixels the probes do not see, which ``certify_frame`` checks).

    ``check_filter``: first compare the hardware trilinear filter with the exact one on a probe at 1 voxel; where
    they differ by more than a quarter of the target (the hardware's 8-bit sub-texel weights, on steep data
    through a steep TF: a bias no step removes), every probe and the choice use the exact filter.

    The cheapest is the one whose probes predict the least ray-casting time at its step (time per sample measured
    on this machine, in this run: a GPU and llvmpipe rank the methods differently). Returns a choice even where
    no method meets the target: ``certified`` is False and ``note`` says why.
    """
    if not (target > 0.0 and math.isfinite(target)):
        raise ValueError(f"max error must be a positive number, got {target!r}")
    start = time.perf_counter()
    early_termination = early_termination_for(target)
    bias = 1.0 - early_termination
    step_budget = safety * target
    log: list = []
    exact_filter, filter_note = (_filter_bias(probe, target, early_termination, log) if check_filter
                                 else (False, ""))
    best = None  # (predicted seconds, QualityChoice)
    fallback = None
    finest_probes = {}  # method -> (its finest probe image, that image's estimated error)
    candidates = {}  # method -> (predicted seconds, QualityChoice) of the methods that met the budget
    for preintegrated in methods:
        search, step, order = _search_method(probe, preintegrated, step_budget, start_step, min_step,
                                             early_termination, max_probes, log, exact_filter)
        if search.images:
            own = _error_at(search.diffs[-1], order) / 2.0 ** order if search.diffs else 0.0
            finest_probes[preintegrated] = (search.images[-1], own)
        if step is None:
            finest = search.steps[-1] if search.steps else min_step
            estimate = (_error_at(search.diffs[-1], order) if search.diffs else math.inf) + bias
            candidate = QualityChoice(target, QualitySetting(finest, preintegrated, early_termination, exact_filter),
                                      estimate,
                                      False, order, note=f"the {'pre-integrated' if preintegrated else 'plain'} "
                                      f"march did not converge to {step_budget:.3g} by step {finest:.4g} voxel")
            if fallback is None or candidate.estimate < fallback.estimate:
                fallback = candidate
            continue
        # the fitted law's error at the chosen step (C s^p through the last pair)
        fitted = _error_at(search.diffs[-1], order) * (step / search.steps[-2]) ** order if search.diffs else 0.0
        choice = QualityChoice(target, QualitySetting(step, preintegrated, early_termination, exact_filter),
                               fitted + bias,
                               fitted + bias <= target, order,
                               certify_order=min(order, _order(search.diffs[:-1])) if len(search.diffs) >= 3
                               else order)
        candidates[preintegrated] = (_predicted_seconds(search, step), choice)
    if candidates:
        best = min(candidates.values(), key=lambda entry: entry[0])
    chosen = best[1] if best is not None else fallback
    if best is not None:
        chosen = replace(chosen, alternatives=[c for t, c in sorted(candidates.values(), key=lambda e: e[0])
                                               if c is not best[1] and t <= METHOD_TIME_AMBIGUITY * best[0]])
    disagreement = _methods_disagree(finest_probes, target)
    if disagreement is not None:
        # Both march the same integral and must converge to the same image; one has a bias the step does not
        # remove (a table artefact). Plain midpoint sampling has no table of its own: trust it.
        note = (f"plain and pre-integrated probes disagree by {disagreement:.3g} at their finest steps (more than "
                "their error estimates)")
        if False in candidates:
            chosen = replace(candidates[False][1], note=note + ": plain chosen", alternatives=[])
        else:
            chosen = replace(chosen, certified=False, trusted=False, alternatives=[],
                             note=note + "; plain did not converge, so neither can be trusted")
    if filter_note:
        chosen = replace(chosen, note=f"{filter_note}; {chosen.note}" if chosen.note else filter_note)
    return replace(chosen, probes=log, search_seconds=time.perf_counter() - start)


def _filter_bias(probe, target: float, early_termination: float, log) -> tuple:
    """``(use the exact filter, note)`` from one plain probe at 1 voxel with each filter."""
    hardware, _entry = _run_probe(probe, QualitySetting(1.0, False, early_termination, False), log)
    exact, entry = _run_probe(probe, QualitySetting(1.0, False, early_termination, True), log)
    difference = _max_diff(hardware, exact)
    entry["difference"] = difference
    if difference > 0.25 * target:
        return True, (f"the hardware filter's 8-bit weights change the image by {difference:.3g}: exact "
                      "filtering")
    return False, ""


def _methods_disagree(finest: dict, target: float):
    """The max difference of the two methods' finest probes where it exceeds both their estimated errors plus a
    quarter of the target (a bias of one of them), else None."""
    if len(finest) < 2:
        return None
    (image_a, error_a), (image_b, error_b) = finest[False], finest[True]
    difference = _max_diff(image_a, image_b)
    return difference if difference > error_a + error_b + 0.25 * target else None


def _richardson(difference: float, ratio: float, order: float) -> float:
    """Error of the finer image of a pair whose steps differ by ``ratio`` (> 1), from their max difference."""
    return difference / (ratio ** order - 1.0)


def _agreed_error(coarse, frame, fine, ratio: float, order: float) -> float:
    """Where a refinement aims: per pixel and channel, the smaller of the frame's errors as its coarser pair
    (``|I(r s) - I(s)| / (r^p - 1)``) and its finer pair (``|I(s) - I(s/2)| / (1 - 2^-p)``) estimate them, at the
    worst one. Where the error follows ``C s^p`` the two agree; where a pixel's error changes sign between steps
    (a sample crossing a sharp TF peak, a silhouette) the larger is an artefact of that pair, and each pair has its
    own such pixels: the finer pair's estimate alone was 1.46x and 1.40x the measured error of the frame (the sharp
    TF and the MRI at 128 x 128, the coarser pair's 1.84x and 1.02x), and the step it asked for 0.72x and 0.82x the
    largest that met the target. Only for aiming: the refined frame is certified by its own pairs."""
    frame = np.asarray(frame, np.float64)
    if not frame.size:
        return 0.0
    from_coarse = np.abs(np.asarray(coarse, np.float64) - frame) / (ratio ** order - 1.0)
    from_fine = np.abs(frame - np.asarray(fine, np.float64)) / (1.0 - 2.0 ** -order)
    return float(np.max(np.minimum(from_coarse, from_fine)))


def _alternating_medians(render, settings: list, rounds: int = 3) -> tuple:
    """``(median seconds per setting, seconds spent, each setting's last frame)``: each setting drawn once untimed (a
    variant's first frame may build its program or tables: llvmpipe compiles a shader on its first draw), then all
    in turn ``rounds`` times, so a machine whose load changes slows them alike."""
    spent = 0.0
    times = [[] for _ in settings]
    last = [render(setting) for setting in settings]
    spent += sum(float(getattr(frame, "seconds", 0.0)) for frame in last)
    for _ in range(rounds):
        for k, setting in enumerate(settings):
            last[k] = render(setting)
            seconds = float(getattr(last[k], "seconds", 0.0))
            times[k].append(seconds)
            spent += seconds
    return [float(np.median(t)) for t in times], spent, last


def _fastest_method(render, choice: QualityChoice) -> tuple:
    """``(the fastest of choice and its alternatives, seconds spent, its frame at twice its step)``, from full frames
    at twice each one's step.

    The probes predict each method's time from a coarser pixel lattice, whose time per sample need not be the full
    frame's (at 128 x 128 the probes are one 32 x 32 tile: llvmpipe draws it on one thread); the full frames at twice
    the steps are what the certificate draws anyway, half the cost of the frame each."""
    options = [choice] + list(choice.alternatives)
    coarse = [replace(c.setting, step_voxels=2.0 * c.setting.step_voxels) for c in options]
    medians, spent, frames = _alternating_medians(render, coarse)
    k = int(np.argmin(medians))
    fastest = options[k]
    if fastest is not choice:
        note = (f"full frames picked {fastest.setting.method} ({min(medians) * 1e3:.3g} ms at twice its step) over "
                f"the probes' {choice.setting.method} ({medians[0] * 1e3:.3g} ms)")
        fastest = replace(fastest, note=f"{fastest.note}; {note}" if fastest.note else note,
                          probes=choice.probes, search_seconds=choice.search_seconds)
    return replace(fastest, alternatives=[]), spent, frames[k]


def _faster_skipping(render, setting: QualitySetting) -> tuple:
    """``(setting with the faster skipping, seconds spent)``, from the frame at twice its step drawn both ways
    (``_alternating_medians``); a tie keeps the setting's own."""
    coarse_step = replace(setting, step_voxels=2.0 * setting.step_voxels)
    ways = [coarse_step, replace(coarse_step, skipping=not setting.skipping)]
    medians, spent, _frames = _alternating_medians(render, ways)
    return replace(setting, skipping=ways[int(np.argmin(medians))].skipping), spent


def certify_frame(render, choice: QualityChoice, max_retries: int = 2, min_step: float = 0.001,
                  check_skipping: bool = False):
    """Render the chosen setting at full size and certify it on every pixel; returns ``(result, choice)``.

    ``render(setting)`` draws the whole frame (``.color``). The frame at step ``s`` is compared with one at ``2 s``
    (half its cost); the Richardson estimate uses the order the probes observed on this frame, the lower of their
    last two (``certify_order``: the pair ``s, 2 s`` usually lies above the probes' finest, where the order may
    still be lower), clipped to [1, 3].
    Over the target, the frame is also compared with the one at ``s / 2`` (twice its cost), whose difference
    measures the frame's own error, ``e(s) = max |I(s) - I(s/2)| / (1 - 2^-p)``, without the coarser frame's
    erratic worst pixels. Where that is over too, the step shrinks by what the two pairs agree on
    (``0.9 (budget / a)^(1/p)``, between 1/4 and 0.9 of it, ``a`` from ``_agreed_error``) and the frame is drawn
    again and certified the same way. Each estimate compares
    frames at least 2x apart in step: where the step is at least halved, the previous frame is the coarse one;
    where it shrinks less, a frame at twice the new step is drawn beside it (half its cost) rather than settling
    for half the step, up to 2x finer than needed.
    ``choice.estimate`` becomes the full frame's.

    Where the probes found more than one method that meets the target at predicted times within
    ``METHOD_TIME_AMBIGUITY`` of each other (``choice.alternatives``), the full frames at twice each one's step are
    timed first (alternating, medians of three, after one untimed frame each), and the
    fastest is certified: the probes' lattice need not predict the full frame's time per sample.

    ``check_skipping``: the frame at ``2 s`` is also drawn with empty-space skipping toggled, three times each way
    (alternating, after a warm-up); the faster (median) is kept. Skipping changes no pixel, but on a dense volume
    it only costs (1.3 to 1.5x on the benchmark's box and ramp at 512 x 512, llvmpipe) and the probes' lattice does
    not predict the full frame's time. Only for a ``render`` that honours ``setting.skipping``.
    """
    check_seconds, coarse = 0.0, None
    if choice.alternatives:  # the winner's frame at twice its step is the certificate's coarse frame
        choice, check_seconds, coarse = _fastest_method(render, choice)
    setting, target = choice.setting, choice.target
    bias = 1.0 - setting.early_termination
    order = float(np.clip(choice.order if choice.certify_order is None else choice.certify_order, 1.0, 3.0))
    budget = max(target - bias, 0.0)
    result = render(setting)
    if coarse is None:
        coarse = render(replace(setting, step_voxels=2.0 * setting.step_voxels))
        check_seconds += float(getattr(coarse, "seconds", 0.0))
    ratio = 2.0
    if check_skipping:
        setting, seconds = _faster_skipping(render, setting)
        check_seconds += seconds
    for attempt in range(max_retries + 1):
        step_error = _richardson(_max_diff(result.color, coarse.color), ratio, order)
        aim = step_error
        if step_error > budget and 0.5 * setting.step_voxels >= min_step:
            # Over the budget against the coarser frame: measure the frame's own error against the frame at half
            # its step instead, e(s) = max |I(s) - I(s/2)| / (1 - 2^-p). It does not depend on the coarser frame,
            # whose worst pixels may be erratic (a step where a ray's samples fall badly; the smoke at 128 x 128:
            # 4.0e-3 at step 0.80 but 2.9e-3 at 0.90). Where that is over too, the refinement aims by what both
            # pairs agree on (_agreed_error); the next frame is certified by its own pairs all the same.
            fine = render(replace(setting, step_voxels=0.5 * setting.step_voxels))
            check_seconds += float(getattr(fine, "seconds", 0.0))
            step_error = _max_diff(result.color, fine.color) / (1.0 - 2.0 ** -order)
            aim = _agreed_error(coarse.color, result.color, fine.color, ratio, order)
        if step_error <= budget or attempt == max_retries:
            break
        factor = float(np.clip(0.9 * (budget / aim if aim > 0.0 else math.inf) ** (1.0 / order), 0.25, 0.9))
        if setting.step_voxels * factor < min_step:  # no finer step is taken: the estimate stands, not met
            break
        setting = replace(setting, step_voxels=setting.step_voxels * factor)
        check_seconds += float(getattr(result, "seconds", 0.0))
        if factor <= 0.5:
            # the previous frame is the coarse one of a pair at least 2x apart (a closer pair divides its
            # difference by r^p - 1, near zero, and amplifies the sign changes of the error)
            coarse, result, ratio = result, render(setting), 1.0 / factor
        else:
            result = render(setting)
            coarse, ratio = render(replace(setting, step_voxels=2.0 * setting.step_voxels)), 2.0
            check_seconds += float(getattr(coarse, "seconds", 0.0))
    estimate = step_error + bias
    note = choice.note if estimate <= target else (choice.note + "; " if choice.note else "") + (
        f"the full frame's estimate {estimate:.3g} is over the target after {max_retries} refinements")
    return result, replace(choice, setting=setting, estimate=estimate, certified=estimate <= target and choice.trusted,
                           note=note, check_seconds=check_seconds)
