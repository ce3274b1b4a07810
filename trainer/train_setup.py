"""Building a training run: device, process group, model (fresh, DINOv2-initialised or restored),
optimiser, scheduler, grad-scaler, sampler and data loader, restored from the checkpoint when
resuming (:func:`_setup`)."""

from __future__ import annotations

import functools
import os
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from frameio.errors import ConfigError
from frameio.shards import is_shard_url
from trainer.checkpoint import CheckpointError, load_checkpoint, load_state_strict, set_rng_state
from trainer.collate import collate_prepared, default_num_workers, worker_init
from trainer.data import FrameDataset, StreamingFrames
from trainer.resume import _check_resume_settings, _StreamState, config_differences
from trainer.sampling import StepBatchSampler
from trainer.train_step import lr_factor

if TYPE_CHECKING:
    from trainer.train import TrainConfig


def _pick_device(name: str, local_rank: int) -> torch.device:
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    if name == "cuda" and torch.cuda.is_available():
        return torch.device(f"cuda:{local_rank}")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} asked for but CUDA is not available")
    return dev


def _amp_dtype(amp: str, device: torch.device) -> torch.dtype | None:
    if device.type != "cuda" or amp == "off":
        return None
    if amp == "bf16" or (amp == "auto" and torch.cuda.is_bf16_supported()):
        return torch.bfloat16
    return torch.float16


def _param_groups(model: torch.nn.Module, config: TrainConfig) -> list[dict]:
    enc = list(model.encoder_parameters())
    dec = list(model.decoder_parameters())
    enc_ids = {id(p) for p in enc}
    dec_ids = {id(p) for p in dec}
    if enc_ids & dec_ids:
        raise ValueError(f"model {config.model}: encoder and decoder parameter groups overlap")
    rest = [p for p in model.parameters() if id(p) not in enc_ids and id(p) not in dec_ids]
    dec = dec + rest  # parameters outside both groups train at the decoder rate
    return [
        {"params": [p for p in enc if p.requires_grad], "lr": config.lr_encoder, "name": "encoder"},
        {"params": [p for p in dec if p.requires_grad], "lr": config.lr_decoder, "name": "decoder"},
    ]


def tie_branch_init(model: torch.nn.Module) -> bool:
    """Copy the RGB encoder branch's weights into the depth branch (same architecture); returns
    False when the model has no such pair (nothing done)."""
    enc = getattr(model, "encoder", None)
    rgb, dep = getattr(enc, "rgb", None), getattr(enc, "depth", None)
    if not isinstance(rgb, torch.nn.Module) or not isinstance(dep, torch.nn.Module):
        return False
    dep.load_state_dict(rgb.state_dict(), strict=True)
    return True


class _Dist:
    """Process-group facts (a single process is rank 0 of 1)."""

    def __init__(self):
        self.world_size = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world_size > 1
        self.owns_group = False

    def init(self, device: torch.device) -> None:
        import torch.distributed as dist

        if self.enabled and not dist.is_initialized():
            dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
            self.owns_group = True

    def mean(self, value: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return value
        import torch.distributed as dist

        value = value.detach().clone()
        dist.all_reduce(value)
        return value / self.world_size

    def close(self) -> None:
        if self.owns_group:
            import torch.distributed as dist

            dist.destroy_process_group()


@dataclass
class _Run:
    """Everything a training step needs (built by :func:`_setup`)."""

    config: TrainConfig
    device: torch.device
    dist: _Dist
    model: torch.nn.Module
    net: torch.nn.Module
    model_config: dict
    optimizer: torch.optim.Optimizer
    scheduler: object
    scaler: torch.amp.GradScaler
    amp_dtype: torch.dtype | None
    sampler: StepBatchSampler
    loader: torch.utils.data.DataLoader
    ckpt_path: Path
    start_step: int
    losses: list[float]
    skipped: dict


def _build_model(config: TrainConfig, ckpt_path: Path, resume: bool):
    """(model, model_config, resume payload or None): a fresh model, initialised from DINOv2, from
    tied branches, or with the checkpoint's weights (whose model config must match)."""
    from trainer.models.model import LEGACY_FIELDS, migrate_config
    from trainer.models.registry import build_model

    torch.manual_seed(config.seed)
    model = build_model(config.model, **config.model_overrides)
    model_config = dict(model.config)
    payload = None
    if resume and ckpt_path.is_file():
        payload = load_checkpoint(ckpt_path)
        try:
            stored = migrate_config(payload["model_config"])
        except ValueError as exc:
            raise CheckpointError(f"{ckpt_path}: {exc}") from None
        differ = config_differences(stored, model_config)
        legacy = set(LEGACY_FIELDS.get(int(payload["model_config"].get("config_version", 1)), {}))
        if differ and {d.split(":")[0] for d in differ} <= legacy:
            # A run started before a layout change: it continues with its own (older) layout.
            model = build_model(**stored)
            model_config, differ = dict(model.config), []
        if differ:
            raise CheckpointError(
                f"{ckpt_path}: checkpoint is for model {stored.get('name')!r} with other settings "
                f"({'; '.join(differ)}); "
                "use another --out, --fresh, or --set the checkpoint's values"
            )
        _check_resume_settings(ckpt_path, payload.get("train_config"), config)
        load_state_strict(model, payload["model"], str(ckpt_path))
    elif config.init:
        from trainer.models.dinov2 import load_dinov2

        load_dinov2(model, config.init)
    elif config.same_init_branches:
        tie_branch_init(model)
    return model, model_config, payload


def _init_loader_worker(worker_id: int) -> None:
    worker_init(worker_id)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _setup(config: TrainConfig, resume: bool) -> _Run:
    """Device, process group, model, optimiser, scheduler, scaler, sampler and loader of a run,
    restored from ``<out>/checkpoint.pt`` when resuming."""
    dist_info = _Dist()
    device = _pick_device(config.device, dist_info.local_rank)
    dist_info.init(device)
    ckpt_path = Path(config.out_dir) / "checkpoint.pt"
    model, model_config, payload = _build_model(config, ckpt_path, resume)
    model.to(device)
    optimizer = torch.optim.AdamW(_param_groups(model, config), weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(s, config.lr_halving_steps))
    amp_dtype = _amp_dtype(config.amp, device)
    scaler = torch.amp.GradScaler("cuda", enabled=amp_dtype == torch.float16)
    streaming = any(is_shard_url(d) for d in config.data.data_dirs)
    dataset = None if streaming else FrameDataset(config.data)
    start_step, losses, skipped = 0, [], {"no_valid_ground_truth": 0, "non_finite_loss": 0}
    if payload is not None:
        if "optimizer" not in payload:
            raise CheckpointError(f"{ckpt_path}: a weights-only checkpoint cannot be resumed")
        optimizer.load_state_dict(payload["optimizer"])
        scheduler.load_state_dict(payload["scheduler"])
        scaler.load_state_dict(payload["scaler"])
        start_step = int(payload["step"])
        losses = [float(x) for x in payload.get("losses", [])]
        skipped |= payload.get("skipped", {})
        set_rng_state(payload["rng"])
    from trainer.preprocess import depth_options

    collate_fn = functools.partial(collate_prepared, **depth_options(model_config))
    # what both data paths draw: batch ``step`` of this rank is a pure function of these
    steps = dict(
        config=config.data,
        batch_size=config.batch_size,
        total_steps=config.iterations,
        seed=config.seed,
        warmup_steps=config.warmup_steps,
        rank=dist_info.rank,
        world_size=dist_info.world_size,
        start_step=start_step,
    )
    if streaming:
        dataset = StreamingFrames(**steps, collate_fn=collate_fn)
        sampler = _StreamState(start_step, config.seed, dist_info.rank, dist_info.world_size)
    else:
        sizes = dataset.dataset_sizes if config.data.data_weights is not None else None
        sampler = StepBatchSampler(len(dataset), **steps, dataset_sizes=sizes)
        if payload is not None:
            sampler.load_state_dict(payload["sampler"] | {"start_step": start_step})
    net = model
    if dist_info.enabled:
        # No find_unused_parameters: the parameters no output depends on (the depth branch's last
        # block and norm, the mask tokens) are frozen by the model, so every trainable one gets a
        # gradient each step and DDP need not traverse the graph to find the rest.
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    workers = default_num_workers() if config.num_workers < 0 else config.num_workers
    loader = torch.utils.data.DataLoader(
        dataset,
        **({"batch_size": None} if streaming else {"batch_sampler": sampler, "collate_fn": collate_fn}),
        num_workers=workers,
        # Workers: one thread each, and Ctrl-C ignored (it reaches the whole process group; the main
        # process stops gracefully, trainer.stopping, instead of losing a worker mid-batch).
        worker_init_fn=_init_loader_worker,
        # Not fork: a worker forked after the parent ran OpenCV's or OpenMP's thread pools can hang
        # on a lock inherited mid-use (seen with cv2.resize); forkserver children start clean.
        multiprocessing_context="forkserver" if workers > 0 else None,
        pin_memory=device.type == "cuda",
        persistent_workers=False,
        # Its own generator: creating the iterator must not consume the (restored) global RNG.
        generator=torch.Generator().manual_seed(config.seed),
    )
    return _Run(
        config,
        device,
        dist_info,
        model,
        net,
        model_config,
        optimizer,
        scheduler,
        scaler,
        amp_dtype,
        sampler,
        loader,
        ckpt_path,
        start_step,
        losses,
        skipped,
    )
