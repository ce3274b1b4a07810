"""Checkpointing and exact resume of a training run: what may change between a run and its
resume, the refusal of other changed settings, and the checkpoint a run writes."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from trainer.checkpoint import CheckpointError, rng_state, save_checkpoint

if TYPE_CHECKING:
    from trainer.train import TrainConfig
    from trainer.train_setup import _Run


RESUME_FREE_KEYS = frozenset(
    {
        "iterations",
        "working_max_side",
        "checkpoint_every",
        "log_every",
        "image_every",
        "num_workers",
        "device",
        "out_dir",
        "max_skipped_share",
    }
)
"""Train settings that may change between a run and its resume without breaking exactness."""


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(old: dict, new: dict, ignore: frozenset = frozenset()) -> list[str]:
    """``"key: old 'a', now 'b'"`` for every (dotted) key whose JSON value differs, except keys
    whose first component is in ``ignore``."""
    a = _flat(json.loads(json.dumps(old, default=str)))
    b = _flat(json.loads(json.dumps(new, default=str)))
    keys = sorted(k for k in set(a) | set(b) if k.split(".")[0] not in ignore and a.get(k) != b.get(k))
    return [f"{k}: checkpoint {a.get(k)!r}, now {b.get(k)!r}" for k in keys]


def _check_resume_settings(ckpt_path: Path, stored: dict | None, config: TrainConfig) -> None:
    """Refuse a resume whose settings differ from the checkpoint's (other than RESUME_FREE_KEYS).

    The optimizer and scheduler state carry the old learning rates and the sampler the old seed, so
    a changed ``--lr-*``, ``--seed``, ``--batch-size`` or data setting would be silently half-applied.
    Settings added to TrainConfig after the checkpoint was written take their defaults.
    """
    if stored is None:
        return
    try:
        stored = type(config).from_dict(stored).to_dict()
    except (TypeError, ValueError, KeyError):
        pass  # compare the raw dict: the differences are then named below
    differ = config_differences(stored, config.to_dict(), RESUME_FREE_KEYS)
    if differ:
        shown = "; ".join(differ[:3]) + (f"; and {len(differ) - 3} more" if len(differ) > 3 else "")
        raise CheckpointError(
            f"{ckpt_path}: cannot resume exactly with different settings ({shown}); repeat "
            "the original command (only iterations and logging may change), or use another --out / --fresh"
        )


@dataclass
class _StreamState:
    """The sampler state of a streaming run (its batches are a function of the step, like
    :class:`trainer.data.StepBatchSampler`'s; the shuffle buffers restart on resume)."""

    start_step: int
    seed: int
    rank: int
    world_size: int

    def state_dict(self) -> dict:
        return dataclasses.asdict(self) | {"streaming": True}


def _save(run: _Run, step_done: int) -> None:
    save_checkpoint(
        run.ckpt_path,
        {
            "model_config": run.model_config,
            "train_config": run.config.to_dict(),
            "model": run.model.state_dict(),
            "step": step_done,
            "optimizer": run.optimizer.state_dict(),
            "scheduler": run.scheduler.state_dict(),
            "scaler": run.scaler.state_dict(),
            "sampler": run.sampler.state_dict() | {"start_step": step_done},
            "rng": rng_state(),
            "losses": run.losses,
            "skipped": dict(run.skipped),
        },
    )
