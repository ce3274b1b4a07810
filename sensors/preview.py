"""Dataset previews with the sensors' panels (``dtof preview --sensor PRESET --augment PRESET``).

The drawing is :mod:`viz.preview` (the panel registry, the default panels, the contact sheet,
the rows and the HTML index); this module adds the panels that need the sensors core before it
draws: :func:`sensors.viz.register_sensor_panels` (sparse depth over the RGB and zone histograms
of ``dtof/PRESET.npz``) and :func:`sensors.imagespace.viz.register_augment_panels` (samples of the
image-space simulator's families).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from viz import preview
from viz.preview import DEFAULT_PANELS, PANELS, register_panel


def resolve_panels(panels: Sequence[str], sensor: str | None = None, augment: str | None = None) -> tuple:
    """The panel names to draw: ``panels`` plus the ``--sensor`` and ``--augment`` panels (which
    are registered here); unknown names raise ``ValueError`` listing the known ones."""
    panels = tuple(panels)
    if sensor:
        from sensors.viz import register_sensor_panels

        panels += register_sensor_panels(register_panel, sensor)
    if augment:
        from sensors.imagespace.viz import register_augment_panels

        panels += register_augment_panels(register_panel, augment)
    return preview.check_panels(panels)


def preview_folder_name(
    panels: Sequence[str] = DEFAULT_PANELS, sensor: str | None = None, augment: str | None = None
) -> str:
    """The default output folder of a preview variant, so that variants do not overwrite each
    other: ``preview``, ``preview_sensor-PRESET``, ``preview_augment-PRESET``, and
    ``_panels-A-B`` added for panels other than the default ones."""
    name = "preview"
    if tuple(panels) != tuple(DEFAULT_PANELS):
        name += "_panels-" + "-".join(p.replace(":", "-") for p in panels)
    if sensor:
        name += f"_sensor-{sensor}"
    if augment:
        name += f"_augment-{augment}"
    return name


def make_preview(
    dataset: str | Path,
    out_dir: str | Path | None = None,
    panels: Sequence[str] = DEFAULT_PANELS,
    *,
    sensor: str | None = None,
    augment: str | None = None,
    **options,
) -> Path:
    """:func:`viz.preview.make_preview` with the ``sensor``/``augment`` panels added
    (:func:`resolve_panels`), by default into ``<dataset>/<preview_folder_name(...)>``; returns the
    contact sheet path. ``options`` go to :func:`viz.preview.make_preview` as they are
    (``max_frames``, ``width`` in pixels, ``progress``, ``frames``)."""
    if out_dir is None:
        out_dir = Path(dataset) / preview_folder_name(panels, sensor, augment)
    return preview.make_preview(dataset, out_dir, resolve_panels(panels, sensor, augment), **options)


__all__ = [
    "DEFAULT_PANELS",
    "PANELS",
    "make_preview",
    "preview_folder_name",
    "register_panel",
    "resolve_panels",
]
