"""Depth-completion model of the paper (dual-branch ViT with masked joint attention, DPT decoder),
its losses, training, evaluation, baselines and inference. torch + numpy + cv2 + sensors core."""
