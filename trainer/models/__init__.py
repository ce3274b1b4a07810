"""Depth-completion networks: DINOv2-layout ViT branches with masked joint attention and a
MoGe-2-style DPT decoder. ``registry.build_model(name)`` is the entry point."""
