"""Model benchmark: `run(quick) -> dict` of measured figures (issues 6 and 33).

Forward latency (median of interleaved repeats, batch 1) and peak memory of the paper's model
`dtof_vits` against the PromptDA-like ablation `depth_prompting`, CPU fp32, at 476x630 input:
about 1530 image tokens (34x45 grid) and 1000 depth tokens. Target (issue 33): `dtof_vits` at most
0.8x the latency of `depth_prompting` (issue 6's was 1.3x; the paper: 34 ms vs 30 ms for PromptDA-S
on an A100 in fp16).
Two intra-op threads (all of this machine's cores, as the issue's check runs it); the ratio
of the interleaved runs is what the targets are about, absolute times move with the machine's load.
The time per stage of the forward pass (``trainer.bench_model.stage_profile``) is recorded with the
figures, so the history shows where a change moved the time. The same code runs
``dtof bench model --profile`` (``--threads`` to choose).
"""

from __future__ import annotations


def run(quick: bool) -> dict:
    import os

    from trainer.bench_model import BenchSettings, benchmark_models, stage_profile

    load_before = os.getloadavg()[0]

    repeats = 3 if quick else 7
    results = benchmark_models(
        ["dtof_vits", "depth_prompting"],
        height=476,
        width=630,
        device="cpu",
        dtype="fp32",
        repeats=repeats,
        warmup=1,
        rgb_tokens=None,
        depth_tokens=1000,
        threads=2,
    )
    by_name = {r["model"]: r for r in results}
    ours, prompt = by_name["dtof_vits"], by_name["depth_prompting"]
    ratio = ours["latency_ms"] / prompt["latency_ms"]
    ratio_min = ours["latency_min_ms"] / prompt["latency_min_ms"]
    return {
        "size": "476x630",
        "device": ours["device"],
        "dtype": "fp32",
        "repeats": repeats,
        "dtof_vits_latency_ms": ours["latency_ms"],
        "dtof_vits_latency_min_ms": ours["latency_min_ms"],
        "dtof_vits_peak_mem_mb": ours["peak_mem_mb"],
        "depth_prompting_latency_ms": prompt["latency_ms"],
        "depth_prompting_latency_min_ms": prompt["latency_min_ms"],
        "depth_prompting_peak_mem_mb": prompt["peak_mem_mb"],
        "dtof_vits_gflops": ours["gflops"],
        "depth_prompting_gflops": prompt["gflops"],
        "gflops_ratio": round(ours["gflops"] / prompt["gflops"], 3),
        "latency_ratio_median": round(ratio, 3),
        "latency_ratio_min": round(ratio_min, 3),
        "target_ratio_max": 0.8,
        "meets_target": bool(ratio <= 0.8),
        "stages_ms": stage_profile(
            ["dtof_vits", "depth_prompting"],
            BenchSettings(height=476, width=630, depth_tokens=1000, threads=2, warmup=1),
            rounds=1 if quick else 3,
        ),
        "threads": 2,
        # CPU timings on a shared machine are only comparable within one run: the load says how shared.
        "load_avg_1min_before": round(load_before, 2),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=True), indent=1))
