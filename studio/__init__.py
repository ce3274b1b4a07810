"""Blender side of the studio: builds a SceneSpec in Blender, renders RGB and ground truth with
Cycles and exports the scene for Mitsuba. The only package that imports bpy.

API: :func:`run_batch` (``studio.batch``), imported when first used so that ``import studio``
(and ``studio.passes_defaults``) works without bpy.
"""

from frameio.lazy import lazy_getattr

__version__ = "0.1.0"

_API = {"run_batch": "studio.batch"}
__all__ = ["run_batch"]


__getattr__ = lazy_getattr(globals(), _API)
