"""Mitsuba 3 adapter of the dToF sensor models.

``backend`` picks and sets the Mitsuba variant (process-wide state, isolated here), ``rig`` loads a
frame's exported scene and places the receiver and laser, ``transient`` renders time-resolved
returns with mitransient, ``raycast`` computes first-return (plus optional specular bounce) returns
by direct ray casting. Nothing here is imported by the numpy core.
"""
