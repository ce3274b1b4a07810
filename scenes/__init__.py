"""Scene recipes (TOML) and the deterministic sampler that turns a recipe and a seed into a
plain-data :class:`SceneSpec`. Plain Python + numpy only: no bpy, mitsuba, torch or cv2."""
