"""Blender side of the studio: builds a SceneSpec in Blender, renders RGB and ground truth with
Cycles and exports the scene for Mitsuba. The only package that imports bpy.

API: :func:`run_batch` (``studio.batch``), imported when first used so that ``import studio``
(and ``studio.passes_defaults``) works without bpy.
"""

from frameio.lazy import lazy_exports

__version__ = "0.1.0"

lazy_exports(globals(), {"run_batch": "studio.batch"})
