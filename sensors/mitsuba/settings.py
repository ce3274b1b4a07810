"""Render settings of the Mitsuba adapter (plain data; importing this module loads no renderer)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frameio.errors import ConfigError

MODES = ("transient", "ray")

PATHS_PER_FOOTPRINT = 8192
"""Transient paths per footprint when ``RenderSettings.spp`` is None. Measured on six exported
rooms (``docs/sensors.md``, "Samples per footprint"): at 8192 paths the Monte Carlo spread of a
zone's return is 0.2-0.3 mm in range and 0.15 % in signal (medians), 5-8 % of the SPAD's own
spread, and what the sensor reports is the same within the spread of renderer seeds."""


@dataclass(frozen=True)
class RenderSettings:
    """How the returns are rendered."""

    mode: str = "transient"
    """'transient' (mitransient path tracing, multipath) or 'ray' (first return + specular bounce)."""
    subpixels: int | None = None
    """Sub-pixels per footprint side (>= 1); None = the preset's geometry.subpixels."""
    spp: int | None = None
    """Transient mode: samples per sub-pixel (>= 1); None = 8192 paths per footprint, kept within
    8-64 a sub-pixel: 32 for the 8x8 presets' 16x16 sub-pixels, 8 for the 4x4 presets' 32x32, 64
    where a footprint has 128 sub-pixels or fewer."""
    ray_spp: int = 1
    """Ray mode (and the reflectance probe of transient mode): rays per sub-pixel (>= 1)."""
    max_depth: int = 4
    """Transient mode path depth (Mitsuba convention: 2 = direct only, >= 3 multipath, -1 = no limit)."""
    specular_bounce: bool = True
    """Ray mode: follow one delta-BSDF bounce (mirror, glass) from the first hit."""
    oversample: int | None = None
    """Transient bins per histogram bin (>= 1); finer transients reduce mitransient's box
    quantisation of arrival times (+-half a transient bin). None = enough for bins <= 250 ps."""
    laser_radius_m: float = 1.5e-3
    """Radius of the laser's exit aperture, metres (> 0): finite so specular paths connect."""
    baseline_m: tuple[float, float, float] | None = None
    """Laser position in the receiver frame, metres; None = the preset's extrinsics.emitter_offset_m."""
    azimuth_step_deg: float | None = None
    """Rotating sensors: azimuth resolution override, degrees (> 0); None = the preset's."""
    seed: int = 0
    """Seed of the renderer's sampler (>= 0)."""

    def spp_for(self, sub: int) -> int:
        """Samples per sub-pixel for footprints of ``sub`` x ``sub`` sub-pixels: :attr:`spp`, or
        ``PATHS_PER_FOOTPRINT // sub**2`` kept within 8-64 when it is None."""
        if self.spp is not None:
            return int(self.spp)
        return int(min(64, max(8, PATHS_PER_FOOTPRINT // (int(sub) * int(sub)))))

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"RenderSettings.mode {self.mode!r}: valid modes are {', '.join(MODES)}")
        for name in ("spp", "ray_spp", "oversample"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise ConfigError(f"RenderSettings.{name} must be >= 1, got {getattr(self, name)}")
        if self.subpixels is not None and int(self.subpixels) < 1:
            raise ConfigError(f"RenderSettings.subpixels must be >= 1, got {self.subpixels}")
        if self.max_depth != -1 and self.max_depth < 2:
            raise ConfigError(f"RenderSettings.max_depth must be -1 or >= 2, got {self.max_depth}")
        if not self.laser_radius_m > 0:
            raise ConfigError(f"RenderSettings.laser_radius_m must be > 0, got {self.laser_radius_m}")
        if self.azimuth_step_deg is not None and not self.azimuth_step_deg > 0:
            raise ConfigError(f"RenderSettings.azimuth_step_deg must be > 0, got {self.azimuth_step_deg}")
        if self.seed < 0:
            raise ConfigError(f"RenderSettings.seed must be >= 0, got {self.seed}")
        if self.baseline_m is not None and (
            len(self.baseline_m) != 3 or not all(np.isfinite(float(x)) for x in self.baseline_m)
        ):
            raise ConfigError(
                f"RenderSettings.baseline_m must be 3 finite values (metres), got {self.baseline_m!r}"
            )

    def oversample_for(self, bin_width_s: float) -> int:
        """Transient bins per histogram bin for a histogram bin width."""
        if self.oversample is not None:
            return int(self.oversample)
        return max(1, int(np.ceil(bin_width_s / 250e-12 - 1e-9)))
