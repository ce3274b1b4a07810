"""dToF sensor models: numpy core (SPAD physics, estimation, presets, the paper's image-space
simulator, evaluation protocols) and a Mitsuba adapter (transient and ray-based rendering)."""
