"""The studio's Mitsuba side (design.md section 2, layer 2).

- :mod:`studio.mitsuba.export` (inside Blender): the frame's scene as ``scene/scene.xml`` for the
  dToF sensors and ``scene/scene_rgb.xml`` for the RGB renderer, with baked textures.
- :mod:`studio.mitsuba.scene_rgb` (plain data -> XML, no bpy): the RGB scene's BSDFs, lights and sky.
- :mod:`studio.mitsuba.camera_render` (plain Python with ``mitsuba``): ``rgb.png`` and the
  ground-truth maps of a frame folder rendered by Mitsuba (``python -m studio.mitsuba.camera_render``).
- :mod:`studio.mitsuba.renderer` (inside Blender, no mitsuba import): runs that module in a
  Mitsuba-capable interpreter for ``dtof render --renderer mitsuba``.

Only this subpackage of ``studio`` may import mitsuba or cv2.
"""
