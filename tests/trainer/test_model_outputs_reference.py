"""The model's outputs do not move when its code is made faster (issue 33).

Each registry model that the speed work touches is built from a fixed seed and run on fixed inputs
(small sizes, so that the test is quick on CPU); its depth and mask logits are compared with
``tests/data/model_outputs_reference.npz``, written by the code before the speed changes. Tolerance:
1e-4 of the output's largest magnitude (fp32 kernels on another CPU or thread count round
differently, by about 1e-6). ``pytest --generate-ref`` rewrites the file after an intended change.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from trainer.models.registry import build_model

pytestmark = pytest.mark.trainer

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "model_outputs_reference.npz"
MODELS = ("dtof_vits", "depth_prompting", "joint_attention", "dtof_tiny")
RELATIVE = 1e-4
"""Largest difference allowed, as a share of the reference output's largest magnitude."""


def model_outputs() -> dict[str, np.ndarray]:
    """``{model}/depth`` and ``{model}/mask_logits`` of each model at 98x126 (7x9 tokens), depth 60 tokens."""
    out = {}
    g = torch.Generator().manual_seed(7)
    image = torch.randn(1, 3, 98, 126, generator=g)
    depth = torch.rand(1, 3, 98, 126, generator=g).mul(2).sub(1)
    depth[:, 2] = (depth[:, 2] > 0.6).float()  # a validity channel of 0 / 1
    for name in MODELS:
        torch.manual_seed(0)
        model = build_model(name).eval()
        with torch.inference_mode():
            result = model(image, depth, depth_tokens=60)
        for key, value in result.items():
            out[f"{name}/{key}"] = value.numpy().astype(np.float32)
    return out


def test_outputs_equal_those_of_the_code_before_the_speed_work(reference):
    outputs = model_outputs()

    def write(path: Path) -> None:
        with open(path, "wb") as f:
            np.savez_compressed(f, **outputs)

    def compare(path: Path) -> None:
        with np.load(path) as ref:
            assert sorted(ref.files) == sorted(outputs)
            for key in ref.files:
                expected, got = ref[key], outputs[key]
                assert got.shape == expected.shape, key
                scale = float(np.abs(expected).max())
                worst = float(np.abs(got - expected).max())
                assert worst <= RELATIVE * scale, f"{key}: off by {worst:.3g} (scale {scale:.3g})"

    reference(REFERENCE, write, compare)
