"""Self-describing checkpoints: weights + model config + train config + everything for an exact resume.

A checkpoint is one ``torch.save`` file holding only tensors, numbers, strings, lists, tuples and
dicts, so it loads with ``torch.load(weights_only=True)`` (no pickled code runs). Layout::

    format          "dtof-studio-checkpoint"
    format_version  1
    model_config    model.config (JSON-able, with its ``config_version``; ``build_model(**model_config)``
                    rebuilds it; older versions are migrated on load, see ``model_from_checkpoint``)
    train_config    TrainConfig as a dict (or {} for weights exported without training)
    model           state dict (strictly matched on load)
    step            number of optimisation steps done
    optimizer, scheduler, scaler, sampler     state dicts (absent in weights-only exports)
    rng             {"python": ..., "numpy": ..., "torch": tensor, "cuda": [tensors]}
    losses          per-step total loss history (list of floats)

Writes are atomic (temporary name + rename), so a killed run leaves the previous checkpoint.
"""

from __future__ import annotations

import dataclasses
import os
import random
import re
from pathlib import Path

import numpy as np
import torch

from frameio import FrameError, atomic_write
from frameio.atomic import probe_writable
from frameio.errors import OUTPUT_ERRNOS, OutputError

FORMAT = "dtof-studio-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(FrameError):
    """A checkpoint file that is missing, unreadable, or for another model."""


def rng_state() -> dict:
    """Global RNG states of python, numpy and torch (CPU + CUDA) as weights_only-safe values."""
    py = random.getstate()
    np_state = np.random.get_state()  # noqa: NPY002 (the global state is what is saved)
    state = {
        "python": [py[0], list(py[1]), py[2]],
        "numpy": {
            "name": np_state[0],
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore what :func:`rng_state` saved."""
    py = state["python"]
    random.setstate((int(py[0]), tuple(int(x) for x in py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state(  # noqa: NPY002 (restores the saved global state)
        (n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` (see module docstring) atomically; adds the format tag.

    A full disk or read-only folder raises :class:`frameio.OutputError` naming the file, and the
    previous checkpoint stays as it was (torch's writer reports a full disk as a bare
    ``RuntimeError``; the folder is probed, with the partial file still there, to tell).
    """
    payload = {"format": FORMAT, "format_version": FORMAT_VERSION, **payload}
    path = Path(path)

    def write(tmp: str) -> None:
        try:
            # Our own file object: its descriptor is closed even when torch's writer fails (a writer
            # given the path keeps it open, holding the full disk's space and blocking a remount).
            with open(tmp, "wb") as f:
                torch.save(payload, f)
                f.flush()
                os.fsync(f.fileno())
        except RuntimeError:
            probe_writable(path.parent, 1 << 20)  # OutputError when the disk is full
            raise

    try:
        return atomic_write(path, write, suffix=".pt")
    except OutputError as exc:
        err = OutputError(
            f"{path}: cannot write the checkpoint ({OUTPUT_ERRNOS.get(exc.errno, exc)}); "
            "the previous checkpoint, if any, is intact"
        )
        err.errno = exc.errno
        raise err from None


WEIGHTS_KEYS = ("model_config", "train_config", "model", "step")
"""What a weights-only export keeps (enough for ``dtof infer`` / ``dtof eval``; not for resuming)."""


def export_weights(src: str | Path, dst: str | Path) -> Path:
    """Write the weights-only export of checkpoint ``src`` to ``dst`` (``WEIGHTS_KEYS``: no
    optimizer, scheduler, sampler or RNG state, so about a third of a training checkpoint)."""
    payload = load_checkpoint(src)
    return save_checkpoint(dst, {k: payload[k] for k in WEIGHTS_KEYS if k in payload})


def _load_failure(path: Path, exc: Exception) -> str:
    """Why ``torch.load`` failed, in a clause: torch's own messages run to a paragraph of advice
    (the miniz note, the ``weights_only`` history); the first sentence, or the unpickler's reason,
    names the fault."""
    if path.stat().st_size == 0:
        return "empty file"
    text = " ".join(str(exc).split())
    _, sep, reason = text.partition("WeightsUnpickler error: ")
    if sep:
        text = reason.split(" Check the documentation")[0]
    first = re.split(r"(?<=[.!?]) ", text, maxsplit=1)[0][:200]
    if sep:
        first = f"weights_only unpickling refused it: {first}"
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Load a checkpoint with ``weights_only=True``; errors name the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:
        raise CheckpointError(
            f"{path}: not a readable dtof-studio checkpoint ({_load_failure(path, exc)})"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a dtof-studio checkpoint (no format tag '{FORMAT}')")
    if int(payload.get("format_version", -1)) > FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format {payload['format_version']} is newer than this code "
            f"({FORMAT_VERSION})"
        )
    for key in ("model_config", "model"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint has no '{key}'")
    check_payload(payload, str(path))
    return payload


def _found(value) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text[:60]}{'...' if len(text) > 60 else ''}"


def check_payload(payload: dict, where: str) -> None:
    """The types a checkpoint's ``model_config`` and ``model`` must have, and finite weights; a
    :class:`CheckpointError` naming ``where``, the key path, what was expected and what was found.

    Non-finite weights are refused here, at load, rather than turning every prediction into NaN
    (or, after ``nan_to_num``, all-zero depth that looks like a result)."""
    config = payload["model_config"]
    if not isinstance(config, dict) or not all(isinstance(k, str) for k in config):
        raise CheckpointError(
            f"{where}: model_config: expected a dict of model settings, found {_found(config)}"
        )
    version = config.get("config_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise CheckpointError(
            f"{where}: model_config.config_version: expected a whole number >= 1, found {_found(version)}"
        )
    name = config.get("name")
    if not isinstance(name, str) or not name:
        raise CheckpointError(f"{where}: model_config.name: expected a model name, found {_found(name)}")
    state = payload["model"]
    if not isinstance(state, dict) or not state:
        raise CheckpointError(
            f"{where}: model: expected a state dict (name -> tensor), found {_found(state)}"
        )
    for key, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{where}: model.{key}: expected a tensor, found {_found(value)}")
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise CheckpointError(
                f"{where}: model.{key}: expected finite weights, found {bad} of {value.numel()} NaN or "
                "infinite (a diverged run?); use an earlier checkpoint"
            )


def load_state_strict(model: torch.nn.Module, state: dict, where: str) -> None:
    """``load_state_dict(strict=True)`` with an error naming ``where`` and the mismatching keys/shapes."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [
        f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
        for k in own
        if k in state and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    if missing or unexpected or shapes:

        def head(items):
            return ", ".join(items[:5]) + (f" (+{len(items) - 5} more)" if len(items) > 5 else "")

        parts = []
        if missing:
            parts.append(f"missing keys {head(missing)}")
        if unexpected:
            parts.append(f"unexpected keys {head(unexpected)}")
        if shapes:
            parts.append(f"shape mismatches {head(shapes)}")
        raise CheckpointError(f"{where}: weights do not match the model: " + "; ".join(parts))
    model.load_state_dict(state, strict=True)


def model_from_checkpoint(
    path: str | Path, expected_model: str | None = None, map_location: str | torch.device = "cpu"
) -> tuple[torch.nn.Module, dict]:
    """Rebuild the model a checkpoint describes and load its weights strictly.

    ``expected_model``: when given, a checkpoint of another registry model is refused with an error
    naming the file and both names. The stored model config is migrated to this code's config
    version first (``models.model.migrate_config``: a version-1 config rebuilds the version-1
    layout); the weights must then match that architecture strictly, or the error names the
    differing keys. ``payload["model_config"]`` is replaced by the migrated config.
    Returns ``(model in eval mode, payload)``.
    """
    from trainer.models.model import migrate_config
    from trainer.models.registry import build_model

    payload = load_checkpoint(path, map_location)
    try:
        config = migrate_config(payload["model_config"])
    except ValueError as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    payload["model_config"] = config
    name = config.get("name")
    if expected_model is not None and name != expected_model:
        raise CheckpointError(f"{path}: checkpoint is for model '{name}', expected '{expected_model}'")
    from trainer.models.model import DtofModelConfig
    from trainer.models.registry import MODEL_NAMES

    if name not in MODEL_NAMES:
        raise CheckpointError(
            f"{path}: model_config.name: expected one of {', '.join(MODEL_NAMES)}, found {name!r}"
        )
    known = {f.name for f in dataclasses.fields(DtofModelConfig)}
    unknown = sorted(set(config) - known)
    if unknown:
        raise CheckpointError(
            f"{path}: model_config.{unknown[0]}: unknown model setting"
            + (f" (and {', '.join(unknown[1:])})" if unknown[1:] else "")
            + "; expected a field of trainer.models.model.DtofModelConfig"
        )
    try:
        model = build_model(**config)
    except Exception as exc:
        raise CheckpointError(
            f"{path}: model_config of model '{name}' does not build ({type(exc).__name__}: {exc})"
        ) from None
    load_state_strict(model, payload["model"], str(path))
    model.eval()
    return model, payload
