"""One GPU check of the trainer (issue 17), run by ``bench/gpu_check.sh``; writes one JSON.

Sections (each timed, each caught: a failure is recorded, the others still run):

- ``latency``: ``dtof_vits`` and ``depth_prompting`` forward latency (median of interleaved
  repeats, batch 1, fp16 autocast) and peak memory (``torch.cuda.max_memory_allocated``, each model
  in a fresh process) at 476x630 with 1530 image and 1000 depth tokens (``trainer.bench_model``).
- ``train``: a 300-step AMP training run of ``dtof_vits`` initialised from a synthetic
  DINOv2-layout state dict (``models.dinov2.synthetic_dinov2_state_dict``, saved and loaded as
  ``--init`` would) on procedurally generated frames; reports the loss curve's first and last
  means (``loss_down``) and whether the loss's forward makes a host sync
  (``torch.cuda.set_sync_debug_mode("error")``: the anchors are sampled on the device).
- ``eval``: the evaluation harness (``random500``) on held-out synthetic frames with the trained
  checkpoint, fp16 autocast (the library default on CUDA), against nearest fill and IP-Basic.
- ``mitsuba``: one VL53L5CX 8x8 transient frame with Mitsuba's ``cuda_ad_mono`` variant (in a
  child process, so drjit's CUDA context stays out of torch's).
- ``studio``: ``dtof render --device gpu`` of 20 frames of two recipes at 640x480, s/frame split
  into the Cycles render and the fixed costs, and ``dtof simulate`` of 20 frames on the GPU
  (:func:`studio_run`). The latency section also records the time per stage of the forward pass.

Without CUDA every section is skipped with a message saying so; ``--tiny`` (the CPU test) instead
runs the latency, train and eval code paths at toy sizes (``dtof_tiny``, fp32, a few steps) so
the script itself is exercised; the Mitsuba CUDA section is still skipped.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path


def _section(name: str, fn, results: dict) -> None:
    t0 = time.perf_counter()
    try:
        results[name] = fn()
    except Exception as exc:  # noqa: BLE001 (recorded; the other sections still run)
        results[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()[-2000:]}
    results[name]["section_s"] = round(time.perf_counter() - t0, 2)
    shown = json.dumps({k: v for k, v in results[name].items() if k != "traceback"})
    print(f"[gpu_check] {name}: {shown[:400]}", flush=True)


def _skip(reason: str) -> dict:
    return {"skipped": reason}


def latency(cuda: bool, tiny: bool) -> dict:
    from trainer.bench_model import BenchSettings, benchmark_models, stage_profile

    if cuda:
        rows = benchmark_models(
            ["dtof_vits", "depth_prompting"],
            device="cuda",
            dtype="fp16",
            height=476,
            width=630,
            rgb_tokens=None,
            depth_tokens=1000,
            repeats=20,
            warmup=3,
        )
        stages = stage_profile(
            ["dtof_vits", "depth_prompting"],
            BenchSettings(device="cuda", dtype="fp16", height=476, width=630, depth_tokens=1000, warmup=3),
            rounds=5,
        )
        ratio = round(rows[0]["latency_ms"] / rows[1]["latency_ms"], 3)
        return {"rows": rows, "ratio_latency": ratio, "stages_ms": stages}
    if not tiny:
        return _skip("CUDA not available: fp16 latency/memory of dtof_vits vs depth_prompting not measured")
    rows = benchmark_models(
        ["dtof_tiny"],
        isolated_memory=False,
        device="cpu",
        dtype="fp32",
        height=28,
        width=42,
        depth_tokens=4,
        repeats=2,
        warmup=0,
    )
    tiny_settings = BenchSettings(model="dtof_tiny", height=28, width=42, depth_tokens=4, warmup=0)
    stages = stage_profile(["dtof_tiny"], tiny_settings, rounds=1)
    return {"cpu_smoke": True, "rows": rows, "stages_ms": stages}


def _dataset(root: Path, tiny: bool) -> int:
    """Write the synthetic frames; returns their count (the last 4 are held out for eval)."""
    from trainer.data import write_synthetic_dataset

    return len(
        write_synthetic_dataset(root, 6, 64, 48, seed=0)
        if tiny
        else write_synthetic_dataset(root, 24, 320, 240, seed=0)
    )


def train_run(cuda: bool, tiny: bool, work: Path, steps: int) -> dict:
    import torch

    from trainer.data import DataConfig
    from trainer.models.dinov2 import synthetic_dinov2_state_dict
    from trainer.train import TrainConfig, train

    if not cuda and not tiny:
        return _skip("CUDA not available: the 300-step AMP training run was not made")
    root = work / "synth"
    n_frames = _dataset(root, tiny)
    init = None
    if not tiny:
        init = str(work / "dinov2_synthetic.pth")
        torch.save(synthetic_dinov2_state_dict(), init)
    data = DataConfig(
        data_dirs=(str(root),),
        frames=(0, n_frames - 4),
        pipeline="flash:100-1500",
        crop_pixels=(2000, 3000) if tiny else (40_000, 76_000),
        aspect_range=(0.75, 1.5),
    )
    cfg = TrainConfig(
        data=data,
        out_dir=str(work / "run"),
        model="dtof_tiny" if tiny else "dtof_vits",
        init=init,
        iterations=steps,
        batch_size=2 if tiny else 4,
        lr_encoder=1e-4 if tiny else 2e-5,
        lr_decoder=1e-3 if tiny else 2e-4,
        warmup_fraction=0.0,
        max_tokens_per_patch=2.0,
        num_workers=0 if tiny else 4,
        checkpoint_every=10**9,
        log_every=10,
        image_every=0,
        device="cuda" if cuda else "cpu",
        amp="auto",
    )
    result = train(cfg, progress=False)
    losses = result.losses
    k = max(1, len(losses) // 10)
    first, last = sum(losses[:k]) / k, sum(losses[-k:]) / k
    out = {
        "model": cfg.model,
        "steps": result.steps,
        "seconds": round(result.seconds, 1),
        "amp": ("bf16" if torch.cuda.is_bf16_supported() else "fp16") if cuda else "off (CPU)",
        "loss_first_mean": round(first, 4),
        "loss_last_mean": round(last, 4),
        "loss_down": last < first,
        "checkpoint": str(result.checkpoint),
        "n_frames": n_frames,
    }
    if cuda:
        out["loss_forward_host_syncs"] = _loss_sync_check()
    return out


def _loss_sync_check() -> str:
    """'none' when the loss forward runs under sync debug mode 'error', else the error text."""
    import torch

    from trainer.losses import depth_completion_loss

    dev = torch.device("cuda")
    g = torch.Generator(device=dev).manual_seed(0)
    gt = torch.rand(2, 1, 96, 128, device=dev, generator=g) + 1
    valid = torch.rand(2, 1, 96, 128, device=dev, generator=g) > 0.2
    pred = gt * (1 + 0.1 * torch.randn(2, 1, 96, 128, device=dev, generator=g))
    K = torch.tensor([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]], device=dev).expand(2, 3, 3)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        depth_completion_loss(pred, torch.zeros_like(pred), gt, valid, K, generator=g)
        return "none"
    except RuntimeError as exc:
        return f"sync: {exc}"[:300]
    finally:
        torch.cuda.set_sync_debug_mode("default")


def eval_run(cuda: bool, tiny: bool, work: Path, train_section: dict) -> dict:
    from trainer.evaluate import default_methods, run_evaluation

    ckpt = train_section.get("checkpoint")
    if not ckpt:
        return _skip(
            "no checkpoint from the train section ("
            + str(train_section.get("skipped") or train_section.get("error"))
            + ")"
        )
    root = work / "synth"
    n = int(train_section["n_frames"])
    device = "cuda" if cuda else "cpu"
    methods = default_methods(ckpt, device=device, amp="auto")

    def held_out(_di, folder):
        return int(folder.name) >= n - 4

    r = run_evaluation(
        methods, [root], ["random500"], work / "eval", device=device, frame_filter=held_out, progress=False
    )
    avg = {
        m: {k: round(float(v), 5) for k, v in e["average"].items()}
        for m, e in r["results"]["random500"]["methods"].items()
    }
    return {
        "device": device,
        "autocast": "fp16" if cuda else "off (CPU)",
        "random500": avg,
        "timing_note": "model time_ms: network on the device only, CPU preprocessing excluded",
    }


_MITSUBA_CHILD = r"""
import json, time, numpy as np
from sensors.mitsuba import backend
variant = backend.use_variant("cuda_ad_mono")
from sensors.mitsuba import rig, transient
from sensors.mitsuba.shapes import room
from sensors.preset import get_preset
p = get_preset("vl53l5cx_8x8")
r8 = rig.build_rig(p, np.eye(4))
scene = rig.build_scene(room(), r8)
bins = transient.TimeBins(p.timing.n_bins, p.timing.bin_width_s, p.timing.start_s)
def frame():
    return transient.render_transient(scene, r8.footprints, r8.world_from_sensor, bins, sub=16, spp=64,
                                      max_depth=4, seed=1)
t = time.perf_counter(); out = frame(); first = time.perf_counter() - t
t = time.perf_counter(); out = frame(); warm = time.perf_counter() - t
print(json.dumps({"variant": variant, "first_s": round(first, 3), "warm_s": round(warm, 3),
                  "histogram_sum": float(np.asarray(out.histogram).sum()), "bins": p.timing.n_bins}))
"""


def mitsuba_run(cuda: bool) -> dict:
    if not cuda:
        return _skip("CUDA not available: the Mitsuba cuda_ad_mono transient frame was not rendered")
    proc = subprocess.run([sys.executable, "-c", _MITSUBA_CHILD], capture_output=True, text=True, timeout=240)
    if proc.returncode != 0:
        return {"error": f"child exited {proc.returncode}", "stderr": proc.stderr[-2000:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


STUDIO_RECIPES = ("indoor_room", "street")
"""The two recipes the GPU render check renders (a furnished room and the street)."""


def _dtof(*argv: str, timeout_s: float) -> float:
    """Run ``dtof ARGV`` in a fresh process; its wall time in s (raises with its stderr on failure)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from dtof.cli import main; sys.exit(main(sys.argv[1:]))", *argv],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"dtof {' '.join(argv[:3])} ... exited {proc.returncode}: {proc.stderr[-1500:]}")
    return time.perf_counter() - t0


def studio_run(cuda: bool, tiny: bool, work: Path) -> dict:
    """``dtof render --device gpu`` of 20 frames of each of :data:`STUDIO_RECIPES` at 640x480 (default
    quality), s/frame split into the Cycles render and the fixed costs (sampling, build, bake and
    export, ground truth, writes: the manifest's ``total - render``); then ``dtof simulate`` of the
    first recipe's frames with ``vl53l5cx_8x8`` on ``cuda_ad_mono``, s/frame over the whole command.
    ``tiny`` on CPU: 2 frames at 64x48, 1 spp, llvm, to exercise the path."""
    from frameio import read_manifest

    if not cuda and not tiny:
        return _skip("CUDA not available: the GPU render and simulate of 20 frames were not run")
    frames, (w, h) = (2, (64, 48)) if tiny else (20, (640, 480))
    device, variant = ("gpu", "cuda_ad_mono") if cuda else ("cpu", "llvm_ad_mono")
    out: dict = {"frames": frames, "size": f"{w}x{h}", "device": device}
    for recipe in STUDIO_RECIPES:
        folder = work / f"studio_{recipe}"
        argv = ["render", "--recipe", f"scenes/{recipe}.toml", "--count", str(frames), "--seed", "0"]
        argv += ["--out", str(folder), "--width", str(w), "--height", str(h), "--device", device]
        argv += ["--samples", "1", "--no-denoise"] if tiny else []
        wall = _dtof(*argv, timeout_s=900)
        records = [r for r in read_manifest(folder).values() if r.get("status") == "ok"]
        totals = [r["timings_s"]["total"] for r in records]
        renders = [r["timings_s"].get("render", 0.0) for r in records]
        out[recipe] = {
            "ok": len(records),
            "wall_s_per_frame": round(wall / frames, 3),
            "render_s_per_frame": round(sum(renders) / max(1, len(records)), 3),
            "fixed_s_per_frame": round((sum(totals) - sum(renders)) / max(1, len(records)), 3),
        }
    folder = work / f"studio_{STUDIO_RECIPES[0]}"
    wall = _dtof("simulate", str(folder), "--sensor", "vl53l5cx_8x8", "--variant", variant, timeout_s=900)
    out["simulate_vl53l5cx_8x8"] = {"variant": variant, "wall_s_per_frame": round(wall / frames, 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="bench/gpu_check.json", help="JSON to write")
    parser.add_argument("--tiny", action="store_true", help="toy sizes; on CPU exercise the code paths")
    parser.add_argument("--steps", type=int, help="training steps (default 300; 4 with --tiny)")
    parser.add_argument("--cpu", action="store_true", help="ignore CUDA even when present")
    args = parser.parse_args(argv)
    import torch

    cuda = torch.cuda.is_available() and not args.cpu
    steps = args.steps or (4 if args.tiny else 300)
    results: dict = {
        "cuda": cuda,
        "device": torch.cuda.get_device_name(0) if cuda else f"cpu ({platform.machine()})",
        "torch": torch.__version__,
        "tiny": bool(args.tiny),
    }
    if not cuda:
        print(
            "[gpu_check] CUDA is not available: the CUDA parts (fp16 latency/memory, AMP training, "
            "autocast eval, Mitsuba cuda_ad_mono) are skipped"
            + ("; --tiny runs the code paths on CPU at toy sizes" if args.tiny else ""),
            flush=True,
        )
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        _section("latency", lambda: latency(cuda, args.tiny), results)
        _section("train", lambda: train_run(cuda, args.tiny, work, steps), results)
        _section("eval", lambda: eval_run(cuda, args.tiny, work, results["train"]), results)
        _section("mitsuba", lambda: mitsuba_run(cuda), results)
        _section("studio", lambda: studio_run(cuda, args.tiny, work), results)
    results["total_s"] = round(time.perf_counter() - t0, 1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"[gpu_check] wrote {out} in {results['total_s']} s", flush=True)
    failed = [k for k in ("latency", "train", "eval", "mitsuba", "studio") if "error" in results.get(k, {})]
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
