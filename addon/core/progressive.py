"""Progressive refinement of the viewport: coarse while the view or a setting changes, full quality once it rests.

A *level* draws every ``stride``-th pixel (the frame is stretched over the region) at ``step_scale`` times the
step; its work is ``1 / (stride^2 step_scale)`` of a full frame. After a change the first redraw takes the finest
level whose predicted time fits the frame budget; each later redraw takes the next finer level until the full
one (stride 1, the scene's step), which equals the final render's pixels. The opacity correction is exact at any
step, so a coarse level is as bright as the full one: refinement sharpens, it never changes the exposure.

The full frame's time is learnt from the redraws of a refinement chain (each followed at once by the next): the
interval from one draw's start to the next is the draw's cost, whatever the GPU does asynchronously. Pure
Python: the viewport gives it a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Level", "LEVELS", "Refinement"]


@dataclass(frozen=True)
class Level:
    """One quality level: pixel stride and step multiple (1, 1 is full quality)."""

    stride: int
    step_scale: float

    @property
    def work(self) -> float:
        return 1.0 / (self.stride * self.stride * self.step_scale)

    @property
    def final(self) -> bool:
        return self.stride == 1 and self.step_scale == 1.0

    def size(self, width: int, height: int) -> tuple:
        """The level's image size for a region of ``width x height`` pixels."""
        return max(1, math.ceil(width / self.stride)), max(1, math.ceil(height / self.stride))


#: Coarse to full: 1/512, 1/64, 1/8 and all of a full frame's work (a 256^3 volume at 1280 x 720 takes
#: seconds a full frame on llvmpipe: only the coarsest level answers at once there).
LEVELS = (Level(8, 8.0), Level(4, 4.0), Level(2, 2.0), Level(1, 1.0))

#: Weight of a new measurement in the running estimate of the full frame's time.
SMOOTHING = 0.5
#: Redraws further apart than this were not chained (the user paused): not a measurement.
MAX_CHAIN_GAP_SECONDS = 2.0


class Refinement:
    """The refinement state of one viewport region.

    ``level_for(signature, budget, now)`` gives the level to draw; ``advance()`` after the draw says whether a
    finer one follows (the caller then asks for a redraw). ``signature`` is anything that changes with the
    image: view, projection, region size, the scene's change revision.
    """

    def __init__(self, levels=LEVELS):
        self.levels = tuple(levels)
        self.signature = None
        self.index = 0
        self.full_seconds = None  # learnt time of a full-quality frame
        self._drawing = None  # (level index, start time) of the last draw, while a chain goes on
        self.draws = 0

    def level_for(self, signature, budget: float, now: float) -> Level:
        self._learn(now)
        if signature != self.signature:
            self.signature = signature
            self.index = self.first_index(budget)
        self._drawing = (self.index, now)
        self.draws += 1
        return self.levels[self.index]

    def first_index(self, budget: float) -> int:
        """The finest level predicted to fit ``budget`` seconds (the coarsest while nothing is learnt)."""
        if self.full_seconds is None:
            return 0
        fitting = [i for i, level in enumerate(self.levels) if self.full_seconds * level.work <= budget]
        return max(fitting) if fitting else 0

    def advance(self) -> bool:
        """After a draw: True (and the next level chosen) while the image is not yet full quality."""
        if self.levels[self.index].final:
            self._drawing = None  # nothing follows at once: the next draw's start is not this one's end
            return False
        self.index += 1
        return True

    def _learn(self, now: float) -> None:
        if self._drawing is None:
            return
        index, start = self._drawing
        seconds = now - start
        if 0.0 < seconds <= MAX_CHAIN_GAP_SECONDS:
            full = seconds / self.levels[index].work
            self.full_seconds = full if self.full_seconds is None else (
                SMOOTHING * full + (1.0 - SMOOTHING) * self.full_seconds)
        self._drawing = None
