"""Names of the forward pass's stages, the labels the model puts on them for the profiler."""

from __future__ import annotations

STAGES: dict[str, str] = {
    "resize": "model.resize_inputs",
    "tokens": "encoder.patch_embed",
    "qkv": "encoder.norm_qkv",
    "attention": "encoder.attention",
    "mlp": "encoder.proj_mlp",
    "taps": "encoder.final_norm",
    "guidance": "model.guidance_cues",
    "neck": "decoder.neck",
    "scales": "decoder.scales",
    "heads": "decoder.heads",
    "output": "decoder.resize_output",
    "finish": "model.finish_outputs",
}
"""Profiler labels (``torch.profiler.record_function``) of the forward pass's stages, in order, for
``dtof bench model --profile`` (``trainer.bench_model.stage_profile``). They do not overlap, so their
times add up to the forward pass; outside a profiler a label costs about a microsecond."""
