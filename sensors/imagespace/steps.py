"""The pipeline machinery: a step is a small frozen object ``step(z_depth, K, rng) -> sparse``.

Inside a pipeline, steps are chained through :meth:`Step.apply`, which takes the current sparse
map (HxW float32 z-depth in metres, 0 = none) and the :class:`GroundTruth` the chain started from
(for the near/far planes, the depth edges and the intrinsics).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from frameio.errors import ConfigError
from sensors.imagespace._common import GroundTruth, check_drawn_ranges, resample_nearest


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


class Step:
    """Base of every simulator step and of :class:`Pipeline`."""

    def __post_init__(self):
        """Check every :func:`drawn_range` field against its bounds (a :class:`ConfigError`
        naming ``<Step>.<field>`` and the value); a step with more checks calls this first."""
        check_drawn_ranges(self)

    def apply(self, sparse: np.ndarray, gt: GroundTruth, rng: np.random.Generator) -> np.ndarray:
        """Transform ``sparse`` (float32 metres, 0 = none; may be modified in place and returned);
        ``gt`` is read-only context.

        ``sparse`` is at the ground truth's resolution, or at a sensor's lower resolution after
        a step that resamples (:class:`~sensors.imagespace.subvga.SubVGA`); steps work at the
        resolution they are given and :meth:`__call__` brings the result back to HxW."""
        raise NotImplementedError

    def __call__(self, z_depth: np.ndarray, K: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Apply the step to a depth map: ``z_depth`` HxW metres (0/NaN/inf = invalid), ``K`` 3x3
        pixels. Returns a new HxW float32 z-depth map in metres, 0 = no measurement."""
        _check_rng(rng)
        gt = GroundTruth.from_depth(z_depth, K)
        out = self.apply(gt.z_depth.copy(), gt, rng)
        return resample_nearest(out, gt.shape).astype(np.float32, copy=False)


@dataclasses.dataclass(frozen=True)
class Pipeline(Step):
    """Steps applied in order; the first usually samples a sensor pattern, the rest degrade it."""

    steps: tuple[Step, ...]
    """The steps, applied left to right."""
    name: str = "custom"
    """Preset name (for logs and figures)."""

    def apply(self, sparse, gt, rng):
        for step in self.steps:
            sparse = step.apply(sparse, gt, rng)
        return sparse


@dataclasses.dataclass(frozen=True)
class OneOf(Step):
    """Applies one of ``choices``, drawn with probabilities proportional to ``weights``."""

    choices: tuple[Step, ...]
    """Candidate steps (e.g. the sensor families)."""
    weights: tuple[float, ...] | None = None
    """Relative weights (>= 0, not all 0); None = uniform."""

    def __post_init__(self):
        if not self.choices:
            raise ConfigError("OneOf needs at least one choice")
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float)
            if w.shape != (len(self.choices),) or np.any(w < 0) or not w.sum() > 0:
                raise ConfigError(
                    f"OneOf weights must be {len(self.choices)} non-negative numbers, got {self.weights!r}"
                )

    def pick(self, rng: np.random.Generator) -> Step:
        if self.weights is None:
            return self.choices[int(rng.integers(len(self.choices)))]
        w = np.asarray(self.weights, dtype=float)
        return self.choices[int(rng.choice(len(self.choices), p=w / w.sum()))]

    def apply(self, sparse, gt, rng):
        return self.pick(rng).apply(sparse, gt, rng)


@dataclasses.dataclass(frozen=True)
class Maybe(Step):
    """Applies ``step`` with probability ``p``, else passes the map through."""

    step: Step
    """The wrapped step."""
    p: float = 0.5
    """Probability of applying it, 0..1."""

    def __post_init__(self):
        if not 0.0 <= self.p <= 1.0:
            raise ConfigError(f"Maybe.p must be in [0, 1], got {self.p}")

    def apply(self, sparse, gt, rng):
        if rng.random() < self.p:
            return self.step.apply(sparse, gt, rng)
        return sparse


@dataclasses.dataclass(frozen=True)
class Identity(Step):
    """Returns the (cleaned) input: every valid pixel is a measurement."""

    def apply(self, sparse, gt, rng):
        return sparse


def chain(*steps: Step, name: str = "custom") -> Pipeline:
    """``Pipeline(steps, name)`` from positional steps."""
    return Pipeline(tuple(steps), name)
