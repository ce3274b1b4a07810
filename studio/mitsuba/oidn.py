"""Intel Open Image Denoise for the Mitsuba renderer's linear RGB (``pyoidn``, OIDN 2.5 on the CPU).

Cycles denoises its beauty pass with OIDN guided by the first hit's albedo and normal; this
module does the same for a Mitsuba render, with the settings of ``dtof render``'s Cycles flags
(``studio.passes_defaults``): ``quality`` HIGH / BALANCED / FAST is OIDN's filter quality, and
``prefilter`` is how the guides are cleaned, as Cycles' ``denoising_prefilter`` does it:

- ``ACCURATE``: each guide is denoised first by OIDN's own auxiliary-image filter (an ``RT`` filter
  with only that guide set), then the colour is denoised with ``cleanAux`` on;
- ``FAST``: the noisy guides go in as they are, ``cleanAux`` off (OIDN accounts for their noise);
- ``NONE``: the guides go in as they are with ``cleanAux`` on (for guides without noise).

The colour is HDR (linear radiance, before exposure and the view transform). Guides: albedo
0..1 and the shading normal in world space, -1..1, as OIDN asks for.
"""

from __future__ import annotations

import sys

import numpy as np

from studio.passes_defaults import DENOISE_PREFILTERS, DENOISE_QUALITIES


def _pyoidn():
    """Import ``pyoidn`` without torch: it imports torch when it is installed, for tensor inputs
    this module never passes, and torch costs a render process a second or more to import."""
    if "pyoidn" in sys.modules or "torch" in sys.modules:
        import pyoidn

        return pyoidn
    sys.modules["torch"] = None  # makes `import torch` raise ImportError while pyoidn loads
    try:
        import pyoidn
    finally:
        del sys.modules["torch"]
    return pyoidn


def oidn_version() -> str:
    """The Open Image Denoise version ``pyoidn`` bundles, e.g. "2.5.1"."""
    return str(_pyoidn().version.oidn_version)


def _check(device, what: str) -> None:
    message = device.get_error()
    if message:
        raise RuntimeError(f"Open Image Denoise, {what}: {message}")


def _run_filter(oidn, device, images: dict[str, np.ndarray], output: np.ndarray, flags: dict, quality: int):
    filt = oidn.Filter(device, oidn.OIDN_FILTER_TYPE_RT)
    try:
        for name, image in images.items():
            filt.set_image(name, image, oidn.OIDN_FORMAT_FLOAT3)
        filt.set_image(oidn.OIDN_IMAGE_OUTPUT, output, oidn.OIDN_FORMAT_FLOAT3)
        for name, value in flags.items():
            filt.set_bool(name, value)
        filt.set_quality(quality)
        filt.commit()
        filt.execute()
        _check(device, f"filter of {', '.join(images)}")
    finally:
        filt.release()


def denoise(
    color: np.ndarray,
    albedo: np.ndarray,
    normal: np.ndarray,
    quality: str = "HIGH",
    prefilter: str = "ACCURATE",
) -> np.ndarray:
    """Denoised HxWx3 float32 linear ``color`` (HDR, >= 0), guided by ``albedo`` (HxWx3, 0..1)
    and ``normal`` (HxWx3 world-space unit vectors, 0 where nothing was hit)."""
    quality, prefilter = quality.upper(), prefilter.upper()
    if quality not in DENOISE_QUALITIES:
        raise ValueError(f"denoise quality {quality!r}: expected one of {', '.join(DENOISE_QUALITIES)}")
    if prefilter not in DENOISE_PREFILTERS:
        raise ValueError(f"denoise prefilter {prefilter!r}: expected one of {', '.join(DENOISE_PREFILTERS)}")
    oidn = _pyoidn()
    level = {
        "HIGH": oidn.OIDN_QUALITY_HIGH,
        "BALANCED": oidn.OIDN_QUALITY_BALANCED,
        "FAST": oidn.OIDN_QUALITY_FAST,
    }
    guides = {
        oidn.OIDN_IMAGE_ALBEDO: np.ascontiguousarray(np.clip(albedo, 0.0, 1.0), dtype=np.float32),
        oidn.OIDN_IMAGE_NORMAL: np.ascontiguousarray(np.clip(normal, -1.0, 1.0), dtype=np.float32),
    }
    colour = np.ascontiguousarray(np.clip(np.nan_to_num(color, nan=0.0, posinf=0.0), 0.0, None), np.float32)
    device = oidn.Device(oidn.OIDN_DEVICE_TYPE_CPU)
    try:
        device.commit()
        _check(device, "CPU device")
        if prefilter == "ACCURATE":
            for name, guide in list(guides.items()):
                clean = np.empty_like(guide)
                _run_filter(oidn, device, {name: guide}, clean, {}, level[quality])
                guides[name] = clean
        out = np.empty_like(colour)
        flags = {"hdr": True, "cleanAux": prefilter != "FAST"}
        _run_filter(oidn, device, {oidn.OIDN_IMAGE_COLOR: colour, **guides}, out, flags, level[quality])
    finally:
        device.release()
    return out
