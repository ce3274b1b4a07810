"""Evaluation harness: the model and the baselines on the same inputs, paper-style tables.

Protocols (the sparse input each frame gets):

- ``random500``, ``spatial``, ``degradation``, ``holes``, ``sweep:N``: ``sensors.protocols``
  (paper section 4.2: 500 random points; 500 points jittered by up to 0.5 % of the diagonal;
  500 points of an eroded/dilated depth; holes covering 20 +- 5 %; N random points), seeded per
  frame from ``(seed, dataset index, frame index)``.
- ``sweep``: every ``sweep:N`` of :data:`SWEEP_POINTS`; gives the Figure 5 plot.
- ``sensor:PRESET``: the physically simulated map ``<frame>/dtof/PRESET.npz`` (frames without it
  are skipped and counted).
- ``native``: the real sensor's own sparse input of an imported benchmark,
  ``<frame>/dtof/native.npz`` (``dtof import``: KITTI-DC's Velodyne, ZJUL5's 8x8 zones; frames
  without it are skipped and counted).

Several dataset folders are scored in one call: each gets its own column block in the Table 1
layout (``trainer.report.markdown_table_main``) and its own entry under every method.

Every method sees the same input; metrics are computed at the full frame resolution against
``z_depth`` where ``mask`` is set (``trainer.metrics``). Per method: the mean wall time of one
completion (after one untimed warm-up call; for a trained model the network on its device only,
between device synchronisations, CPU preprocessing excluded, as ``DepthCompleter.predict``
reports it; for the weight-free baselines the whole call) and the largest peak memory increase over its calls,
warm-up included (CUDA: ``torch.cuda.max_memory_allocated`` above the memory held before the call;
CPU: resident set size sampled every millisecond above the size before the call; on CPU this is
the working memory of the first call, later calls reuse its pages).
"""

from __future__ import annotations

import ctypes
import itertools
import math
import os
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from frameio import (
    NATIVE_SENSOR,
    ConfigError,
    FrameError,
    ensure_dir,
    read_sensor_depth,
    sensor_path,
)
from sensors.protocols import SWEEP_POINTS
from trainer.baselines import BASELINES, Completer
from trainer.metrics import METRIC_NAMES, depth_metrics, mean_metrics

# SWEEP_POINTS: the one list of sparsity-sweep point counts, shared with sensors.protocols.
BASE_PROTOCOLS = ("random500", "spatial", "degradation", "holes")
NATIVE_PROTOCOL = "native"
"""Protocol whose input is each frame's ``dtof/native.npz`` (the real sensor of an imported set)."""

TIMING_NOTE = (
    "Times: a trained model's is its network on the device (forward and de-normalisation between two "
    "device synchronisations, after a warm-up call; CUDA in fp16 autocast unless set otherwise); its CPU "
    "preprocessing (nearest fill, log normalisation, host-to-device copy) is excluded. A weight-free "
    "baseline's is the whole call."
)
"""The sentence ``eval.md`` ends with (and ``eval.json`` holds as ``timing``)."""


def check_protocol(protocol: str) -> str:
    """Validate a protocol name (see module docstring); returns it."""
    if protocol in BASE_PROTOCOLS or protocol == "sweep":
        return protocol
    if protocol.startswith("sweep:"):
        n = protocol.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ConfigError(f"protocol {protocol!r}: sweep:N needs a positive integer N")
        return protocol
    if protocol.startswith("sensor:") and len(protocol) > len("sensor:"):
        return protocol
    if protocol == NATIVE_PROTOCOL:
        return protocol
    raise ConfigError(
        f"unknown protocol {protocol!r}; use one of {', '.join(BASE_PROTOCOLS)}, sweep, sweep:N, "
        "sensor:PRESET, native"
    )


def frame_seed(seed: int, dataset_index: int, frame_index: int) -> int:
    """Per-frame protocol seed (a 32-bit integer from a SeedSequence)."""
    return int(np.random.SeedSequence([seed, dataset_index, frame_index]).generate_state(1)[0])


def protocol_input(protocol: str, frame, seed: int, source=None) -> np.ndarray | None:
    """The sparse input of a frame under ``protocol`` (HxW float32 metres), None when the frame
    lacks the physical map of ``sensor:PRESET`` (or ``dtof/native.npz`` for ``native``).
    ``source``: where the frame came from (``trainer.data`` folder or shard source), for the
    physical maps of a shard sample."""
    if protocol.startswith("sensor:") or protocol == NATIVE_PROTOCOL:
        preset = NATIVE_SENSOR if protocol == NATIVE_PROTOCOL else protocol.split(":", 1)[1]
        if source is not None:
            if not source.sensors([preset]):
                return None
            return source.sensor_depth(preset, (frame.height, frame.width))
        path = sensor_path(frame.path, preset)
        if not path.is_file():
            return None
        return read_sensor_depth(path, (frame.height, frame.width))
    from sensors.protocols import make_protocol_input

    z = np.where(frame.mask, frame.z_depth, 0.0).astype(np.float32)
    return np.asarray(make_protocol_input(protocol, z, frame.K, seed), dtype=np.float32)


class _MallInfo2(ctypes.Structure):
    """glibc's ``struct mallinfo2`` (glibc >= 2.33): byte counts of the malloc heap."""

    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
            "keepcost",
        )
    ]  # fmt: skip


def _heap_meter():
    """A function returning the bytes malloc has handed out and not taken back (heap chunks in use +
    mmapped chunks), or None where glibc's ``mallinfo2`` is missing (musl, macOS, old glibc)."""
    try:
        fn = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):
        return None
    fn.restype = _MallInfo2

    def in_use() -> int:
        info = fn()
        return int(info.uordblks + info.hblkhd)

    return in_use


class PeakMemory:
    """Context manager: peak memory increase (bytes) while the block runs.

    CUDA (``device`` of type cuda): allocator peak. CPU: the bytes malloc has handed out (glibc's
    ``mallinfo2``; numpy, OpenCV and torch's CPU tensors all allocate through it), sampled by a
    thread every ``interval_s``, minus their number when the block began. The resident set size
    (the fallback where ``mallinfo2`` is missing) hides memory that malloc reuses from earlier
    calls: a 20 MB array allocated after a few others were freed grows it by 0.1 MB, so most
    methods read 0.0 MB there. The sampling thread runs when the interpreter switches to it (every
    ``sys.getswitchinterval()``, 5 ms, at the most), so a peak that lasts less than that may be
    missed: meant for methods that run tens of milliseconds or more.
    """

    def __init__(self, device: str = "cpu", interval_s: float = 0.001):
        self.device, self.interval_s = str(device), interval_s
        self.peak_bytes = 0
        self._stop = threading.Event()
        self._meter = _heap_meter() or self._rss

    @staticmethod
    def _rss() -> int:
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except OSError:
            import resource

            return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

    def _sample(self) -> None:
        while not self._stop.is_set():
            self._max = max(self._max, self._meter())
            self._stop.wait(self.interval_s)

    def __enter__(self) -> PeakMemory:
        if self.device.startswith("cuda"):
            import torch

            torch.cuda.synchronize()
            self._base = torch.cuda.memory_allocated()
            torch.cuda.reset_peak_memory_stats()
        else:
            self._base = self._max = self._meter()
            self._thread = threading.Thread(target=self._sample, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.device.startswith("cuda"):
            import torch

            torch.cuda.synchronize()
            self.peak_bytes = max(0, torch.cuda.max_memory_allocated() - self._base)
        else:
            self._stop.set()
            self._thread.join()
            self._max = max(self._max, self._meter())
            self.peak_bytes = max(0, self._max - self._base)


def _timed_call(fn, frame, sparse, device: str, warm: bool, peaks: list[int]):
    """One completion, timed: (prediction, seconds, peak bytes). With ``warm``, an untimed first
    call pays the one-time costs (kernel selection, buffers) first; its memory is appended to
    ``peaks``, since on CPU later calls reuse the pages it mapped. A trained model reports its
    network time (``last_seconds``: CPU preprocessing excluded)."""
    if warm:
        with PeakMemory(device) as mem:
            fn(frame.rgb, sparse, frame.K)
        peaks.append(mem.peak_bytes)
    with PeakMemory(device) as mem:
        t0 = time.perf_counter()
        pred = fn(frame.rgb, sparse, frame.K)
        if device.startswith("cuda"):
            import torch

            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
    return pred, float(getattr(fn, "last_seconds", dt)), mem.peak_bytes


def _method_summary(
    per: dict[str, list[dict]], names: list[str], times: list[float], peaks: list[int]
) -> dict:
    """Mean metrics of one method per dataset, their average, time and peak memory, per-frame rows."""
    entry = {n: mean_metrics(per[n]) for n in names}
    valid = [entry[n] for n in names if entry[n]["n_frames"] > 0]
    avg = {k: float(np.mean([e[k] for e in valid])) if valid else math.nan for k in METRIC_NAMES}
    avg["n_frames"] = int(sum(e["n_frames"] for e in valid))
    avg["time_ms"] = float(1000 * np.mean(times)) if times else math.nan
    avg["peak_memory_mb"] = float(np.max(peaks) / 2**20) if peaks else math.nan
    entry["average"] = avg
    entry["per_frame"] = {n: per[n] for n in names}
    return entry


def evaluate_protocol(
    methods: Mapping[str, Completer],
    data_dirs: Sequence[str | Path],
    protocol: str,
    seed: int = 0,
    max_frames: int | None = None,
    device: str = "cpu",
    frame_filter=None,
    progress: bool = True,
    keep_outputs: int = 0,
    bad_shards: str = "stop",
) -> dict:
    """Run every method on every frame of ``data_dirs`` under one protocol (not ``sweep``).

    Returns a JSON-able dict: ``protocol``, ``datasets`` (names), ``methods[m][dataset]`` = mean
    metrics (+ ``time_ms``, ``peak_memory_mb``, ``n_frames``), ``methods[m]["average"]`` = mean
    over datasets, ``skipped`` (frames without input), and ``examples`` (the first
    ``keep_outputs`` frames' arrays, not JSON: removed by :func:`strip_examples`).
    ``frame_filter(dataset_index, frame_path) -> bool`` selects frames (held-out splits).
    ``data_dirs`` entries may be frame-folder datasets or tar shards (a shard folder, a ``.tar``
    pattern, or a URL streamed with the ``webdataset`` opener); ``bad_shards`` says what a bad
    shard does (``skip`` or ``stop``, see ``trainer.data.DataConfig``).
    """
    check_protocol(protocol)
    if protocol == "sweep":
        raise ValueError("evaluate_protocol runs one protocol; use evaluate_sweep for 'sweep'")
    if not methods:
        raise ValueError("no method to evaluate")
    names = [Path(d).name for d in data_dirs]
    if len(set(names)) != len(names):
        names = [f"{Path(d).parent.name}/{Path(d).name}" for d in data_dirs]
    per: dict[str, dict[str, list[dict]]] = {m: {n: [] for n in names} for m in methods}
    times: dict[str, list[float]] = {m: [] for m in methods}
    peaks: dict[str, list[int]] = {m: [] for m in methods}
    warmed: set[str] = set()
    skipped = 0
    examples = []
    jobs = []
    from trainer.data import iter_sources

    for di, d in enumerate(data_dirs):
        frames = (s for s in iter_sources(d, bad_shards) if frame_filter is None or frame_filter(di, s.path))
        jobs += [(di, s) for s in itertools.islice(frames, max_frames)]
    if not jobs:
        raise FrameError(f"no frame to evaluate in {', '.join(map(str, data_dirs))}")
    iterator = jobs
    if progress:
        from tqdm import tqdm

        iterator = tqdm(jobs, desc=f"eval {protocol}", unit="frame", dynamic_ncols=True)
    for di, source in iterator:
        folder = source.path
        frame = source.load(("rgb", "z_depth", "mask"))
        sparse = protocol_input(protocol, frame, frame_seed(seed, di, int(folder.name)), source)
        if sparse is None or not (np.isfinite(sparse) & (sparse > 0)).any():
            skipped += 1
            continue
        gt_mask = frame.mask & (frame.z_depth > 0)
        example = (
            {
                "frame": source.name,
                "rgb": frame.rgb,
                "gt": frame.z_depth,
                "mask": gt_mask,
                "sparse": sparse,
                "pred": {},
            }
            if len(examples) < keep_outputs
            else None
        )
        for m, fn in methods.items():
            pred, dt, peak = _timed_call(fn, frame, sparse, device, warm=m not in warmed, peaks=peaks[m])
            warmed.add(m)
            if pred.shape != frame.z_depth.shape:
                raise ValueError(
                    f"method {m} returned shape {pred.shape} for {folder} ({frame.z_depth.shape} expected)"
                )
            times[m].append(dt)
            peaks[m].append(peak)
            row = depth_metrics(pred, frame.z_depth, gt_mask)
            row["frame"] = folder.name
            per[m][names[di]].append(row)
            if example is not None:
                example["pred"][m] = pred
        if example is not None:
            examples.append(example)
    out_methods = {m: _method_summary(per[m], names, times[m], peaks[m]) for m in methods}
    return {
        "protocol": protocol,
        "datasets": names,
        "methods": out_methods,
        "skipped": skipped,
        "seed": seed,
        "examples": examples,
    }


def strip_examples(result: dict) -> dict:
    """A copy of a result without the in-memory example arrays (JSON-able)."""
    return {k: v for k, v in result.items() if k != "examples"}


def evaluate_sweep(
    methods: Mapping[str, Completer],
    data_dirs: Sequence[str | Path],
    seed: int = 0,
    points: Sequence[int] = SWEEP_POINTS,
    **kwargs,
) -> dict:
    """The sparsity sweep: ``sweep:N`` for each N; ``sweep[method][N]`` = Rel averaged over datasets."""
    runs = {}
    for n in points:
        runs[int(n)] = strip_examples(
            evaluate_protocol(methods, data_dirs, f"sweep:{n}", seed=seed, **kwargs)
        )
    sweep = {m: {n: runs[n]["methods"][m]["average"]["rel"] for n in runs} for m in methods}
    return {"protocol": "sweep", "points": [int(n) for n in points], "sweep": sweep, "runs": runs}


def default_methods(
    ckpt: str | Path | None,
    ablations: Mapping[str, str | Path] | None = None,
    device: str = "cpu",
    rgb_tokens: int | None = None,
    depth_tokens: int | None = None,
    amp: bool | str = "auto",
    working_max_side: int | None = None,
) -> dict[str, Completer]:
    """The model (when ``ckpt``), each ablation checkpoint, and the weight-free baselines.

    amp: autocast of the checkpoints on CUDA (``infer.amp_dtype``: "auto" / "fp16" = float16 as
    the paper's timings, "bf16", "off"); ignored on CPU. working_max_side: the size each checkpoint
    runs at (None: the one it was trained for, ``TrainConfig.working_max_side``; 0: every frame
    at its own size); the baselines always run at the frame's size."""
    from trainer.infer import DepthCompleter

    methods: dict[str, Completer] = {}
    for label, path in ([("model", ckpt)] if ckpt else []) + list((ablations or {}).items()):
        c = DepthCompleter.from_checkpoint(
            path,
            device=device,
            rgb_tokens=rgb_tokens,
            depth_tokens=depth_tokens,
            amp=amp,
            working_max_side=working_max_side,
        )
        name = c.name if label == "model" else label
        methods[f"{name} (ours)" if label == "model" else name] = c
    methods["nearest fill"] = BASELINES["nearest"]
    methods["IP-Basic"] = BASELINES["ip_basic"]
    methods["linear interp."] = BASELINES["linear"]
    return methods


def run_evaluation(
    methods: Mapping[str, Completer],
    data_dirs: Sequence[str | Path],
    protocols: Sequence[str],
    out_dir: str | Path,
    seed: int = 0,
    max_frames: int | None = None,
    device: str = "cpu",
    frame_filter=None,
    progress: bool = True,
    sweep_points: Sequence[int] = SWEEP_POINTS,
) -> dict:
    """Evaluate every protocol; write ``eval.json``, ``eval.md`` (tables) and ``sweep.png``.

    Returns ``{"results": {protocol: result}, "markdown": str, "files": [...]}``.
    """
    from frameio import atomic_write_text, write_json
    from trainer.report import markdown_table_extra, markdown_table_main, markdown_table_noise, plot_sweep

    protocols = [check_protocol(p) for p in protocols]
    out = Path(out_dir)
    ensure_dir(out)
    results: dict[str, dict] = {}
    md = [f"# Evaluation ({', '.join(map(str, data_dirs))})\n"]
    files = []
    for p in protocols:
        if p == "sweep":
            r = evaluate_sweep(
                methods,
                data_dirs,
                seed=seed,
                points=sweep_points,
                max_frames=max_frames,
                device=device,
                frame_filter=frame_filter,
                progress=progress,
            )
            files.append(plot_sweep(r["sweep"], out / "sweep.png", "Rel vs. number of input points"))
            md.append("## Sparsity sweep (Rel %, averaged over datasets)\n")
            md.append("| Method | " + " | ".join(str(n) for n in r["points"]) + " |")
            md.append("|---|" + "---|" * len(r["points"]))
            for m, pts in r["sweep"].items():
                md.append(f"| {m} | " + " | ".join(f"{100 * pts[n]:.2f}" for n in r["points"]) + " |")
            md.append("")
        else:
            r = strip_examples(
                evaluate_protocol(
                    methods,
                    data_dirs,
                    p,
                    seed=seed,
                    max_frames=max_frames,
                    device=device,
                    frame_filter=frame_filter,
                    progress=progress,
                )
            )
            md.append(f"## Protocol {p} (Table 1 layout)\n")
            md.append(markdown_table_main(r))
            md.append(markdown_table_extra(r))
            if r["skipped"]:
                md.append(f"{r['skipped']} frame(s) skipped: no input for {p}.\n")
        results[p] = r
    if any(p in results for p in ("spatial", "degradation", "holes")):
        md.append("## Robustness to noise (Table 2 layout, Rel %)\n")
        md.append(markdown_table_noise(results))
    sized = {m: fn.working_max_side for m, fn in methods.items() if getattr(fn, "working_max_side", None)}
    if sized:
        md.append(
            "Working size: "
            + "; ".join(
                f"{m} completes frames whose longer side exceeds {px} px at {px} px"
                for m, px in sized.items()
            )
            + " (the size it was trained for; `dtof eval --working-size 0` runs it at the frame's size), "
            "scored at the frame's size like every method.\n"
        )
    md.append(TIMING_NOTE + "\n")
    text = "\n".join(md)
    files.append(atomic_write_text(out / "eval.md", text))
    files.append(write_json(out / "eval.json", _jsonable({**results, "timing": TIMING_NOTE})))
    return {"results": results, "markdown": text, "files": [str(f) for f in files]}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def evaluate_checkpoints(
    data_dirs: Sequence[str | Path],
    protocols: Sequence[str] = ("random500",),
    ckpt: str | Path | None = None,
    ablations: Mapping[str, str | Path] | None = None,
    out_dir: str | Path | None = None,
    frames=None,
    max_frames: int | None = None,
    seed: int = 0,
    device: str = "auto",
    rgb_tokens: int | None = None,
    depth_tokens: int | None = None,
    amp: str = "auto",
    working_max_side: int | None = None,
) -> dict:
    """``dtof eval``: the model ``ckpt`` and the ``ablations`` checkpoints (none: baselines only)
    against the baselines, with :func:`run_evaluation`. ``out_dir`` default: ``<ckpt folder>/eval``,
    or ``eval/`` without a checkpoint. ``frames``: frame indices to use of every dataset (a
    ``frameio.selection.FrameSelection`` or any container of ints; None = all). ``device``:
    ``"auto"`` picks CUDA where available. ``amp``: autocast of the checkpoints on CUDA ("auto" =
    fp16, "bf16", "off"; ignored on CPU). ``working_max_side``: see :func:`default_methods`.
    Returns :func:`run_evaluation`'s dict."""
    from trainer.infer import resolve_device

    device = resolve_device(device)
    methods = default_methods(
        ckpt,
        ablations,
        device=device,
        rgb_tokens=rgb_tokens,
        depth_tokens=depth_tokens,
        amp=amp,
        working_max_side=working_max_side,
    )
    if out_dir is None:
        out_dir = Path(ckpt).parent / "eval" if ckpt else Path("eval")
    frame_filter = None if frames is None else (lambda _dataset_index, folder: int(folder.name) in frames)
    return run_evaluation(
        methods,
        data_dirs,
        protocols,
        out_dir,
        seed=seed,
        max_frames=max_frames,
        device=device,
        frame_filter=frame_filter,
    )
