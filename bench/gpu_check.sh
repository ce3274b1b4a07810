#!/usr/bin/env bash
# GPU check (issues 17, 30, 33): fp16 latency/memory and the per-stage profile of dtof_vits vs
# depth_prompting at 476x630, a 300-step AMP training run from a synthetic DINOv2-layout state
# dict, the evaluation harness with autocast, a Mitsuba cuda_ad_mono transient frame, and a
# 20-frame GPU render of two recipes (s/frame: render vs fixed costs) with a 20-frame GPU simulate;
# one JSON (default bench/gpu_check.json). Target: under 10 minutes on one H100 (the timeout below).
# Without CUDA the CUDA parts are skipped with a message; --tiny runs the code paths at toy sizes.
#
#   bench/gpu_check.sh [--out FILE.json] [--tiny] [--steps N] [--cpu]
#   PYTHON=/path/to/python bench/gpu_check.sh ...      (default: python3 on PATH)
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
exec timeout "${GPU_CHECK_TIMEOUT_S:-600}" "${PYTHON:-python3}" -m bench.gpu_check "$@"
