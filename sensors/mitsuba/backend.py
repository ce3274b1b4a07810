"""Mitsuba variant selection, done once at the entry point and passed down as a string.

``mi.set_variant`` is process-wide state and mitransient registers its plugins (and picks its
array types) for whatever variant is active when it is first imported. Everything in the adapter
therefore goes through :func:`use_variant`, which sets the variant and (re)imports mitransient so
that its plugins exist for exactly that variant.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

from frameio.errors import ConfigError

DEFAULT_VARIANT = "llvm_ad_mono"
"""Default for dToF: monochromatic (one NIR wavelength), CPU LLVM backend."""

_active: str | None = None


def available_variants() -> list[str]:
    """Variants compiled into the installed Mitsuba (e.g. ``llvm_ad_mono``, ``cuda_ad_rgb``)."""
    import mitsuba as mi

    return list(mi.variants())


def cuda_available() -> bool:
    """True when a CUDA device can be used by Dr.Jit."""
    try:
        import drjit as dr

        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # noqa: BLE001 - no driver, no device: just not available
        return False


def resolve_variant(requested: str | None = None) -> str:
    """Return the variant to use for a request.

    ``None`` or ``"auto"``: ``cuda_ad_mono`` when a GPU is usable, else :data:`DEFAULT_VARIANT`.
    ``"cuda"`` / ``"llvm"``: the ``*_ad_mono`` variant of that backend. Anything else must be one of
    :func:`available_variants`; a scalar variant is rejected because mitransient's integrators and
    films need a vectorised (llvm/cuda) variant.
    """
    variants = available_variants()
    if requested in (None, "", "auto"):
        name = "cuda_ad_mono" if ("cuda_ad_mono" in variants and cuda_available()) else DEFAULT_VARIANT
    elif requested in ("cuda", "llvm"):
        name = f"{requested}_ad_mono"
    else:
        name = requested
    if name not in variants:
        raise ConfigError(
            f"Mitsuba variant {name!r} (requested {requested!r}) is not available; "
            f"valid: {', '.join(variants)}"
        )
    if name.startswith("scalar"):
        raise ConfigError(f"Mitsuba variant {name!r}: transient rendering needs an llvm_* or cuda_* variant")
    if name.startswith("cuda") and not cuda_available():
        raise ConfigError(f"Mitsuba variant {name!r} requested but no CUDA device is usable here")
    if "polarized" in name or "spectral" in name:
        raise ConfigError(
            f"Mitsuba variant {name!r}: the dToF adapter supports *_mono and *_rgb variants only"
        )
    return name


def use_variant(requested: str | None = None) -> str:
    """Set the Mitsuba variant for this process and make mitransient's plugins available for it.

    Returns the variant name actually set. Calling it again with the same variant is free;
    switching variants re-imports mitransient so its plugins are registered for the new one.
    """
    global _active
    name = resolve_variant(requested)
    import mitsuba as mi

    if _active == name and mi.variant() == name:
        return name
    mi.set_variant(name)
    if name.startswith("llvm"):
        _size_thread_pool()
    _reimport_mitransient()
    # The adapter's own Python plugin subclasses the variant's mi.Emitter: register() builds the
    # class on the active variant.
    from . import laser

    laser.register()
    _active = name
    return name


def _size_thread_pool() -> None:
    """Give Dr.Jit's LLVM thread pool this process's share of the cores
    (:func:`sensors.chunks.cpu_threads`: ``OMP_NUM_THREADS`` in a ``--workers`` worker, else the
    cores it may run on). Dr.Jit sizes it to all of the machine's cores by itself, so two
    ``dtof simulate --workers 2`` workers on 2 cores ran 4 kernel threads. The measurements do not
    depend on it (1, 2 and 3 threads give the same arrays, 8x8 transient and VLP-16 ray:
    ``tests/sensors/mitsuba/test_sensors_mitsuba_threads.py`` and exported frames by hand)."""
    import drjit as dr

    from sensors.chunks import cpu_threads

    dr.set_thread_count(cpu_threads())


def _reimport_mitransient() -> ModuleType:
    loaded = [m for m in sys.modules if m == "mitransient" or m.startswith("mitransient.")]
    for m in loaded:
        del sys.modules[m]
    return importlib.import_module("mitransient")


def active_variant() -> str:
    """The variant set through :func:`use_variant`; raises if none was set yet."""
    if _active is None:
        raise RuntimeError(
            "no Mitsuba variant selected: call sensors.mitsuba.backend.use_variant() at the entry point first"
        )
    return _active


def versions() -> dict[str, str]:
    """Versions of the renderer stack, for provenance in output files."""
    import drjit as dr
    import mitsuba as mi

    out = {"mitsuba": mi.__version__, "drjit": dr.__version__}
    try:
        import mitransient

        out["mitransient"] = mitransient.__version__
    except Exception:  # noqa: BLE001 - needs a variant; absent before use_variant
        pass
    return out
