"""Pictures of simulated sensor output: sparse depth over the RGB, zone histograms with peaks.

Reads what ``dtof simulate`` wrote (``<frame>/dtof/<preset>.npz``); draws with :mod:`viz`
(numpy, OpenCV and matplotlib). :func:`sensor_figure` draws one PNG per frame and preset;
:func:`register_sensor_panels` adds the same pictures as panels of ``dtof preview --sensor PRESET``
(:mod:`sensors.preview`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from viz.figures import figure_to_rgb, pyplot, save_figure
from viz.image import overlay_points, resize, text_panel

C_M_S = 299_792_458.0


def pick_zones(record: dict, count: int = 4) -> list[tuple[int, int]]:
    """A few zones worth looking at: the one with the most targets, the strongest, the weakest
    detected and one without a target (when they exist)."""
    nb = record["nb_target_detected"]
    sig = record["target_signal_counts"][..., 0]
    picks: list[tuple[int, int]] = []

    def add(idx):
        rc = tuple(int(i) for i in np.unravel_index(idx, nb.shape))
        if rc not in picks:
            picks.append(rc)

    add(int(np.argmax(nb)))
    det = nb > 0
    if det.any():
        add(int(np.argmax(np.where(det, sig, -np.inf))))
        add(int(np.argmin(np.where(det, sig, np.inf))))
    if (~det).any():
        add(int(np.argmax(~det)))
    flat = np.argsort(-sig.ravel())
    for i in flat:
        if len(picks) >= count:
            break
        add(int(i))
    return picks[:count]


def plot_zone_histograms(ax_list, record: dict, zones: list[tuple[int, int]]) -> None:
    """Counts per bin of each zone with its detected targets marked (dashed: OPL of the target)."""
    hist = record["histogram"]
    bw, t0 = float(record["bin_width_s"]), float(record["start_s"])
    t_ns = (t0 + (np.arange(hist.shape[-1]) + 0.5) * bw) * 1e9
    for ax, (r, c) in zip(ax_list, zones):
        ax.plot(t_ns, hist[r, c], color="k", lw=0.8)
        for k in range(record["target_status"].shape[-1]):
            st = int(record["target_status"][r, c, k])
            if st == 255:
                continue
            opl = 2 * record["target_distance_m"][r, c, k]
            color = {5: "tab:green", 9: "tab:orange"}.get(st, "tab:red")
            ax.axvline(opl / C_M_S * 1e9, color=color, ls="--", lw=1)
            ax.text(
                opl / C_M_S * 1e9,
                ax.get_ylim()[1] * 0.9,
                f" {record['target_distance_m'][r, c, k]:.3f} m\n s{st}",
                color=color,
                fontsize=7,
            )
        ax.set_title(f"zone ({r},{c}): {int(record['nb_target_detected'][r, c])} target(s)", fontsize=8)
        ax.set_xlabel("time (ns)", fontsize=7)
        ax.tick_params(labelsize=6)


def sensor_figure(
    frame_dir: str | Path,
    preset_name: str,
    path: str | Path | None = None,
    zones: list[tuple[int, int]] | None = None,
) -> Path:
    """PNG for one frame and preset: sparse depth over the RGB and (flash/dot sensors) a few zone
    histograms with their detected peaks. Default path: ``<frame>/dtof/<preset>.png``."""
    from frameio import load_frame, read_measurement, sensor_path

    frame_dir = Path(frame_dir)
    rec = read_measurement(sensor_path(frame_dir, preset_name))
    frame = load_frame(frame_dir, fields=("rgb",), allow_distortion=True)  # the npz pixels are distorted too
    scale = max(1, 480 // frame.width)
    width = frame.width * scale
    overlay = overlay_points(frame.rgb, rec["depth"], confidence=rec["confidence"], out_width=width)
    has_hist = "histogram" in rec
    zones = (zones or pick_zones(rec)) if has_hist else []
    n = len(zones)
    cols = (n + 1) // 2
    fig = pyplot().figure(figsize=(5 + 2.8 * cols, 4))
    gs = fig.add_gridspec(2, 1 + cols, width_ratios=[2.2] + [1] * cols)
    ax0 = fig.add_subplot(gs[:, 0])
    ax0.imshow(overlay)
    valid = rec["depth"][rec["depth"] > 0]
    ax0.set_title(
        f"{preset_name}: {valid.size} samples"
        + (f", {valid.min():.2f}-{valid.max():.2f} m" if valid.size else ""),
        fontsize=9,
    )
    ax0.axis("off")
    if n:
        if "target_pixel_uv" in rec:
            for r, c in zones:
                uv = rec["target_pixel_uv"][r, c, 0]
                if np.all(np.isfinite(uv)):
                    x, y = (uv[0] + 0.5) * scale - 0.5, (uv[1] + 0.5) * scale - 0.5
                    ax0.plot(x, y, "w+", ms=8)
                    ax0.text(x, y, f"({r},{c})", color="w", fontsize=7)
        axes = [fig.add_subplot(gs[i % 2, 1 + i // 2]) for i in range(n)]
        plot_zone_histograms(axes, rec, zones)
    fig.tight_layout()
    out = Path(path) if path else sensor_path(frame_dir, preset_name).with_suffix(".png")
    return save_figure(fig, out, dpi=110)


def register_sensor_panels(register_panel, preset_name: str) -> tuple[str, ...]:
    """Register two ``dtof preview`` panels for a preset, using the preview's ``register_panel``
    decorator; returns their names. Frames without the preset's npz show a black panel that says so."""
    from frameio import read_measurement, sensor_path

    def _height(frame, width: int) -> int:
        return max(1, round(frame.height * width / frame.width))

    depth_name, hist_name = f"dtof:{preset_name}", f"dtof_hist:{preset_name}"

    @register_panel(depth_name, ("rgb",))
    def _depth(frame, width):
        p = sensor_path(frame.path, preset_name)
        if not p.exists():
            return text_panel(width, _height(frame, width), f"no dtof/{preset_name}.npz")
        rec = read_measurement(p)
        return overlay_points(frame.rgb, rec["depth"], confidence=rec["confidence"], out_width=width)

    @register_panel(hist_name, ())
    def _hist(frame, width):
        p = sensor_path(frame.path, preset_name)
        h = _height(frame, width)
        if not p.exists():
            return text_panel(width, h, f"no dtof/{preset_name}.npz")
        rec = read_measurement(p)
        if "histogram" not in rec:
            return text_panel(width, h, f"{preset_name}: points only")
        fig, axes = pyplot().subplots(2, 2, figsize=(width / 100, h / 100), dpi=100)
        plot_zone_histograms(axes.ravel(), rec, pick_zones(rec, 4))
        fig.tight_layout(pad=0.3)
        return resize(figure_to_rgb(fig), width, h, nearest=False)

    return depth_name, hist_name
