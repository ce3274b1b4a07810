"""Which frames a step trains on and at which crop size: a pure function of
``(seed, step, rank, slot)``, so a run resumed at step ``s`` sees exactly the batches an
uninterrupted run sees (:class:`StepBatchSampler`), and the dataset mixture weights.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from frameio import ConfigError, FrameError

if TYPE_CHECKING:
    from trainer.data import DataConfig


def mixture_probabilities(weights: Sequence[float], sizes: Sequence[int]) -> np.ndarray:
    """Per-dataset probabilities from weights (checked: one per dataset, >= 0, sum > 0); datasets
    without frames must weigh 0."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(sizes),):
        raise ConfigError(f"data_weights has {w.size} entries for {len(sizes)} dataset folders")
    if not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
        raise ConfigError(f"data_weights must be finite, >= 0 and not all 0, got {list(weights)}")
    for i, (wi, n) in enumerate(zip(w, sizes)):
        if wi > 0 and n <= 0:
            raise ConfigError(f"dataset {i} has weight {wi} but no frame")
    return w / w.sum()


@dataclass(frozen=True)
class SampleKey:
    """What the sampler hands the dataset: which frame, at which size, with which random seed."""

    frame_index: int
    """Index into :attr:`FrameDataset.frames`."""
    height: int
    """Crop height in pixels."""
    width: int
    """Crop width in pixels."""
    seed: tuple[int, ...]
    """Entropy for ``numpy.random.SeedSequence`` of this sample."""


def crop_size_for_step(config: DataConfig, step: int, warmup_steps: int, seed: int) -> tuple[int, int]:
    """Crop ``(height, width)`` of a step: log-uniform area and aspect, smaller during warm-up."""
    rng = np.random.default_rng([seed, 2, step])
    lo, hi = config.crop_pixels
    area = math.exp(rng.uniform(math.log(lo), math.log(hi)))
    a_lo, a_hi = config.aspect_range
    aspect = math.exp(rng.uniform(math.log(a_lo), math.log(a_hi)))
    if step < warmup_steps:
        area *= config.warmup_scale**2
    height = max(8, int(round(math.sqrt(area / aspect))))
    width = max(8, int(round(math.sqrt(area * aspect))))
    return height, width


class StepBatchSampler:
    """Batch sampler whose batch ``step`` depends only on ``(seed, step, rank)``.

    Frames are visited in a fresh permutation per epoch (an epoch is one pass over the frames by
    all ranks together, ``world_size * batch_size`` samples per step); each rank takes its own
    slice, so ranks never see the same sample of a step. Iteration starts at ``start_step``.

    With ``config.data_weights`` (and ``dataset_sizes``, frames per dataset in the order of
    :attr:`FrameDataset.frames`), each sample first draws its dataset with those probabilities
    (seeded by ``(seed, step, rank, slot)``), then takes the frame at its global sample index in
    that dataset's own per-epoch permutation, so a dataset's frames still come without repeats
    within one of its epochs and the draw stays a pure function of the step.
    """

    def __init__(
        self,
        n_frames: int,
        batch_size: int,
        total_steps: int,
        config: DataConfig,
        seed: int,
        warmup_steps: int = 0,
        rank: int = 0,
        world_size: int = 1,
        start_step: int = 0,
        dataset_sizes: Sequence[int] | None = None,
    ):
        if n_frames <= 0:
            raise ValueError("StepBatchSampler needs at least one frame")
        self.n_frames, self.batch_size, self.total_steps = n_frames, batch_size, total_steps
        self.config, self.seed, self.warmup_steps = config, seed, warmup_steps
        self.rank, self.world_size, self.start_step = rank, world_size, start_step
        self._perm_cache: tuple[int, np.ndarray] | None = None
        self._probs = None
        if config.data_weights is not None:
            if dataset_sizes is None or sum(dataset_sizes) != n_frames:
                raise ValueError("data_weights need dataset_sizes (frames per dataset) summing to n_frames")
            self._sizes = [int(n) for n in dataset_sizes]
            self._offsets = np.concatenate([[0], np.cumsum(self._sizes)[:-1]]).astype(np.int64)
            self._probs = mixture_probabilities(config.data_weights, self._sizes)
            self._cum = np.cumsum(self._probs)
            self._dperm: dict[int, tuple[int, np.ndarray]] = {}

    def _dataset_perm(self, d: int, epoch: int) -> np.ndarray:
        cached = self._dperm.get(d)
        if cached is None or cached[0] != epoch:
            cached = (epoch, np.random.default_rng([self.seed, 5, d, epoch]).permutation(self._sizes[d]))
            self._dperm[d] = cached
        return cached[1]

    def _mixture_frame(self, g: int, step: int, slot: int) -> int:
        u = np.random.default_rng([self.seed, 4, step, self.rank, slot]).random()
        d = min(int(np.searchsorted(self._cum, u, side="right")), len(self._sizes) - 1)
        while self._probs[d] == 0:  # rounding at the top of the cumulative sum
            d -= 1
        epoch, pos = divmod(g, self._sizes[d])
        return int(self._offsets[d] + self._dataset_perm(d, epoch)[pos])

    def _perm(self, epoch: int) -> np.ndarray:
        if self._perm_cache is None or self._perm_cache[0] != epoch:
            self._perm_cache = (
                epoch,
                np.random.default_rng([self.seed, 1, epoch]).permutation(self.n_frames),
            )
        return self._perm_cache[1]

    def batch_for_step(self, step: int) -> list[SampleKey]:
        height, width = crop_size_for_step(self.config, step, self.warmup_steps, self.seed)
        keys = []
        for slot in range(self.batch_size):
            g = (step * self.world_size + self.rank) * self.batch_size + slot
            if self._probs is not None:
                frame = self._mixture_frame(g, step, slot)
            else:
                epoch, pos = divmod(g, self.n_frames)
                frame = int(self._perm(epoch)[pos])
            keys.append(SampleKey(frame, height, width, (self.seed, 3, step, self.rank, slot)))
        return keys

    def __iter__(self) -> Iterator[list[SampleKey]]:
        for step in range(self.start_step, self.total_steps):
            yield self.batch_for_step(step)

    def __len__(self) -> int:
        return max(0, self.total_steps - self.start_step)

    def state_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("start_step", "seed", "rank", "world_size", "n_frames")}

    def load_state_dict(self, state: dict) -> None:
        if int(state["n_frames"]) != self.n_frames:
            raise FrameError(
                f"sampler state is for {state['n_frames']} frames, the data now has {self.n_frames}: "
                "an exact resume needs the same datasets"
            )
        self.start_step, self.seed = int(state["start_step"]), int(state["seed"])
