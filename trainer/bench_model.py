"""Forward latency and peak memory of registry models (``dtof bench model``; ``bench/bench_model.py``).

Latency: all models are built in this process and timed interleaved (each round runs every model
once, so the drifting load of a shared machine hits them alike); the median (and the minimum) of
``repeats`` forward passes after ``warmup`` passes, under ``torch.inference_mode``, batch size 1,
random inputs of the given size; on CUDA the device is synchronised around each pass. fp16/bf16
use ``torch.autocast``.

Peak memory: each model in its own fresh process (``multiprocessing`` spawn). On CUDA
``torch.cuda.max_memory_allocated`` (weights + activations, what the paper reports); on CPU the
growth of the process's resident-set high-water mark (VmHWM, reset after the model is built so
that initialisation transients do not count) over its resident size before the model was built:
weights + activations + allocator overhead.

Forward cost: GFLOP counted on the meta device (``torch.utils.flop_counter``), a load-independent
figure to read the latency ratio against."""

from __future__ import annotations

import dataclasses
import gc
import multiprocessing as mp
import resource
import statistics
import time
from dataclasses import asdict, dataclass

import torch

from frameio.errors import ConfigError
from trainer.models.registry import build_model

DTYPES = {"fp32": None, "fp16": torch.float16, "bf16": torch.bfloat16}


@dataclass(frozen=True)
class BenchSettings:
    """One measurement."""

    model: str = "dtof_vits"
    """Registry name."""
    height: int = 476
    """Input height in pixels (RGB and depth input)."""
    width: int = 630
    """Input width in pixels."""
    device: str = "cpu"
    """torch device ("cpu", "cuda", "cuda:1", ...)."""
    dtype: str = "fp32"
    """"fp32", or "fp16"/"bf16" autocast."""
    repeats: int = 5
    """Timed forward passes (median reported), >= 1."""
    warmup: int = 1
    """Untimed passes before timing, >= 0."""
    rgb_tokens: int | None = None
    """Image token count (None: from the input size, 476x630 -> 34x45 = 1530)."""
    depth_tokens: int | None = 1000
    """Depth token count (the issue's ~1000)."""
    threads: int | None = None
    """CPU threads for torch (None: torch's default)."""


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2**20


def _peak_rss_mb() -> float:
    """Resident-set high-water mark (VmHWM) of this process, in MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reset_peak_rss() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0: write 5 to /proc/self/clear_refs)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _setup(s: BenchSettings) -> tuple[torch.device, torch.Tensor, torch.Tensor]:
    if s.dtype not in DTYPES:
        raise ConfigError(f"dtype must be one of {sorted(DTYPES)}, got {s.dtype!r}")
    if s.repeats < 1 or s.warmup < 0:
        raise ConfigError(f"repeats must be >= 1 and warmup >= 0, got {s.repeats}, {s.warmup}")
    if s.threads:
        torch.set_num_threads(s.threads)
    device = torch.device(s.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("--device cuda asked for but torch.cuda.is_available() is False")
    g = torch.Generator().manual_seed(0)
    image = torch.randn(1, 3, s.height, s.width, generator=g).to(device)
    depth = torch.rand(1, 3, s.height, s.width, generator=g).mul(2).sub(1).to(device)
    return device, image, depth


def _timed_forward(
    model: torch.nn.Module, image: torch.Tensor, depth: torch.Tensor, s: BenchSettings
) -> float:
    device = image.device
    cuda = device.type == "cuda"
    autocast = torch.autocast(device.type, dtype=DTYPES[s.dtype], enabled=DTYPES[s.dtype] is not None)
    if cuda:
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    with torch.inference_mode(), autocast:
        out = model(image, depth, rgb_tokens=s.rgb_tokens, depth_tokens=s.depth_tokens)
    if cuda:
        torch.cuda.synchronize(device)
    dt = time.perf_counter() - t0
    if not torch.isfinite(out["depth"]).all():
        raise RuntimeError(f"{s.model}: non-finite output")
    return dt


def _device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"cpu ({torch.get_num_threads()} threads)"


def measure_memory(s: BenchSettings) -> dict:
    """Peak memory (MB) of building ``s.model`` and running ``warmup + 1`` forwards, in this process.

    Meaningful in a fresh process (see ``measure_isolated``): on CPU it is a high-water mark.
    """
    rss_before = _rss_mb()
    device, image, depth = _setup(s)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
        mem_before = torch.cuda.memory_allocated(device)
    model = build_model(s.model).eval().to(device)
    gc.collect()
    _reset_peak_rss()  # forget the transients of building and initialising the model
    # gc.collect and the allocator may hand pages of the process back (a long-lived process such
    # as a test run holds many), so the resident size can fall below rss_before: the growth is
    # taken over the lower of the two, which the reset high-water mark can never undershoot.
    rss_floor = min(rss_before, _rss_mb())
    for _ in range(s.warmup + 1):
        _timed_forward(model, image, depth, s)
    if device.type == "cuda":
        peak_mb = (torch.cuda.max_memory_allocated(device) - mem_before) / 2**20
    else:
        peak_mb = _peak_rss_mb() - rss_floor
    return {
        "peak_mem_mb": round(peak_mb, 1),
        "params_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
    }


def _child(settings: dict, conn) -> None:
    try:
        conn.send(("ok", measure_memory(BenchSettings(**settings))))
    except Exception as exc:  # report to the parent, which raises
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def measure_isolated(s: BenchSettings) -> dict:
    """``measure_memory`` in a fresh spawned process (its own peak, no state from other models)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(asdict(s), child))
    proc.start()
    child.close()
    try:
        status, payload = parent.recv()
    except EOFError:
        proc.join()
        raise RuntimeError(f"benchmark process for {s.model} died (exit code {proc.exitcode})") from None
    proc.join()
    if status != "ok":
        raise RuntimeError(f"benchmark of {s.model} failed: {payload}")
    return payload


def forward_gflops(s: BenchSettings) -> float:
    """Forward cost in GFLOP (matmuls, convolutions, attention; ``torch.utils.flop_counter``), counted
    on the meta device: exact for the architecture and input size, independent of machine load."""
    from torch.utils.flop_counter import FlopCounterMode

    with torch.device("meta"):
        model = build_model(s.model).eval()
        image = torch.empty(1, 3, s.height, s.width)
        depth = torch.empty(1, 3, s.height, s.width)
        counter = FlopCounterMode(display=False)
        with counter, torch.inference_mode():
            model(image, depth, rgb_tokens=s.rgb_tokens, depth_tokens=s.depth_tokens)
    return counter.get_total_flops() / 1e9


def time_models(models: list[str], s: BenchSettings) -> dict[str, list[float]]:
    """Forward times (s) of several models, interleaved: every round runs each model once, so slow
    drifts of a shared machine hit all models alike."""
    device, image, depth = _setup(s)
    built = {name: build_model(name).eval().to(device) for name in models}
    for name, model in built.items():
        for _ in range(s.warmup):
            _timed_forward(model, image, depth, dataclasses.replace(s, model=name))
    times: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(s.repeats):
        for name, model in built.items():
            times[name].append(_timed_forward(model, image, depth, dataclasses.replace(s, model=name)))
    return times


def stage_profile(models: list[str], s: BenchSettings, rounds: int = 3) -> dict[str, dict[str, float]]:
    """Milliseconds per forward pass spent in each stage (``trainer.models.stages.STAGES``), per model.

    The models run interleaved for ``rounds`` profiled passes after ``s.warmup`` plain ones; each
    stage's time is the wall time inside its label (on CUDA the device time of the kernels launched
    there), divided by ``rounds``. ``"other"`` is the rest of the pass (Python between the labels,
    input checks); ``"total"`` the whole profiled pass. Stages a model never enters are absent."""
    from torch.profiler import ProfilerActivity, profile

    from trainer.models.stages import STAGES

    device, image, depth = _setup(s)
    cuda = device.type == "cuda"
    built = {name: build_model(name).eval().to(device) for name in models}
    for name, model in built.items():
        for _ in range(s.warmup):
            _timed_forward(model, image, depth, dataclasses.replace(s, model=name))
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    wall = {name: 0.0 for name in models}
    events = {name: [] for name in models}
    for _ in range(rounds):
        for name, model in built.items():
            with profile(activities=activities) as prof:
                wall[name] += _timed_forward(model, image, depth, dataclasses.replace(s, model=name))
            events[name].append(prof.key_averages())
    out = {}
    for name in models:
        stages: dict[str, float] = {}
        for averages in events[name]:
            for ev in averages:
                if ev.key in STAGES.values():
                    us = ev.device_time_total if cuda else ev.cpu_time_total
                    stages[ev.key] = stages.get(ev.key, 0.0) + us / 1000.0 / rounds
        ordered = {label: round(stages[label], 2) for label in STAGES.values() if label in stages}
        total = 1000.0 * wall[name] / rounds
        ordered["other"] = round(max(0.0, total - sum(ordered.values())), 2)
        ordered["total"] = round(total, 2)
        out[name] = ordered
    return out


def benchmark_models(models: list[str], isolated_memory: bool = True, **settings) -> list[dict]:
    """Latency (interleaved, in this process) and peak memory (each model in a fresh process unless
    ``isolated_memory`` is False) of each model with the same settings (fields of BenchSettings)."""
    s = BenchSettings(model=models[0], **settings)
    times = time_models(models, s)
    results = []
    for name in models:
        sm = dataclasses.replace(s, model=name)
        mem = measure_isolated(sm) if isolated_memory else measure_memory(sm)
        results.append(
            {
                "model": name,
                "size": f"{s.height}x{s.width}",
                "device": _device_name(torch.device(s.device)),
                "dtype": s.dtype,
                "rgb_tokens": s.rgb_tokens,
                "depth_tokens": s.depth_tokens,
                "latency_ms": round(1000 * statistics.median(times[name]), 2),
                "latency_min_ms": round(1000 * min(times[name]), 2),
                "repeats": s.repeats,
                "gflops": round(forward_gflops(sm), 2),
                **mem,
            }
        )
    return results


__all__ = [
    "BenchSettings",
    "benchmark_models",
    "measure_isolated",
    "measure_memory",
    "stage_profile",
    "time_models",
]
