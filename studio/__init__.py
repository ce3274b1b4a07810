"""Blender side of the studio: builds a SceneSpec in Blender, renders RGB and ground truth with
Cycles and exports the scene for Mitsuba. The only package that imports bpy."""

__version__ = "0.1.0"
