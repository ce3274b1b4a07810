"""Default quality of the RGB render, shared by the CLI and :class:`studio.passes.RenderSettings`
without importing bpy (chosen with ``bench/bench_studio.py``; see docs/studio.md)."""

DEFAULTS = {
    "samples": 16,
    "adaptive_threshold": 0.05,
    # Fewer diffuse bounces darken closed rooms visibly (27 dB vs 43 dB PSNR at 16 spp against a
    # 512-spp 12-bounce reference, docs/studio.md) and save no measurable time (Russian roulette).
    "max_bounces": 12,
    "diffuse_bounces": 6,
    "glossy_bounces": 8,
    "transmission_bounces": 12,
    "view_transform": "AgX",
    # OpenImageDenoise: cheaper settings lose 0.4-1 dB or more against a 512-spp reference for
    # 1-2 s of a 640x480 frame (docs/studies/studio-realism-cost.md, "Why street cannot reach 1.3x").
    "denoise_quality": "HIGH",
    "denoise_prefilter": "ACCURATE",
    # Cycles' sampling pattern (where each pixel's samples fall in the path space).
    "sampling_pattern": "TABULATED_SOBOL",
    # Cycles' light tree (which lamp a shading point samples, by its estimated contribution there)
    # against sampling lamps by their power alone.
    "light_tree": True,
    # Baked textures of the Mitsuba export, pixels per pattern period (studio/bake.py): the bake
    # costs ~linear in texels (40 materials at 128 px ~ 4 s on 2 busy cores, at 64 px ~ 1.5 s).
    "bake_px": 64,
}
DENOISE_QUALITIES = ("HIGH", "BALANCED", "FAST")
"""OpenImageDenoise network sizes (Cycles' ``denoising_quality``)."""
DENOISE_PREFILTERS = ("ACCURATE", "FAST", "NONE")
"""How the albedo and normal guides are cleaned before denoising (Cycles' ``denoising_prefilter``)."""
SAMPLING_PATTERNS = ("TABULATED_SOBOL", "BLUE_NOISE", "AUTOMATIC")
"""Cycles' ``sampling_pattern``: the Sobol sequence per pixel, or Sobol dithered by a blue-noise mask
across pixels (the per-pixel error is as large, but spread as high-frequency noise between
neighbours, which a denoiser removes better); AUTOMATIC lets Cycles choose."""
