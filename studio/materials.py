"""Procedural materials as Cycles node trees (no image files): ``scenes/materials.py`` -> bpy.

:func:`pattern_sockets` builds, inside a material's node tree, the texture of a
:class:`scenes.spec.MaterialSpec` from a texture coordinate in metres and returns four sockets:
linear colour, roughness, NIR reflectance and relief height (0..1). The same function is used by
the render material (coordinate = the object's ``dtof_uv`` map) and by the bake material of the
Mitsuba export (coordinate = the bake plane's UV times the pattern period), so both renderers see
one texture.

Every pattern is exactly periodic with period ``pattern_period_m`` along both texture axes:
noise is evaluated in 4D on a flat torus, ``(R cos 2pi u/S, R sin 2pi u/S, R cos 2pi v/S,
R sin 2pi v/S)`` with ``R = S / 2pi`` (locally isometric to the plane, so the noise keeps its
feature size), and grids (planks, tiles, bricks, slabs) have a whole number of cells per period.
One baked period therefore tiles without seams in Mitsuba (``wrap_mode = repeat``).

Families mix the base surface and the secondary one with a mask ``m`` (0 = base, 1 = secondary),
see ``scenes/materials.py`` for the physics of each pair; colour and NIR follow the same mask, so
``nir_reflectance.exr`` varies with the texture.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from frameio.errors import ConfigError, FrameError
from scenes.spec import MaterialSpec

TWO_PI = 2.0 * math.pi
UV_MAP = "dtof_uv"
"""Texture coordinates of every mesh (the UV layer :mod:`studio.build` writes), metres: per face,
the local coordinates in the plane of the face's dominant normal axis, plus the object's
``uv_offset_m``."""
MAX_DETAIL = 1.0
"""Cap on the noise octaves (Blender's Detail) of every pattern: each octave is a 4D Perlin
evaluation on every camera/glossy/transmission shading point (three with bump)."""
_TERNARY = ("MULTIPLY_ADD", "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX", "WRAP", "COMPARE")


def set_attr(obj, attr: str, value) -> None:
    """``setattr`` that skips writes of the value already there (each write updates the tree)."""
    if getattr(obj, attr) != value:
        setattr(obj, attr, value)


_FLOAT_INPUTS = frozenset({"ShaderNodeMath", "ShaderNodeCombineXYZ"})
"""Nodes whose inputs are all float sockets (one ``foreach_set`` writes them all)."""


def _write_float(node, i: int, value: float) -> None:
    """``node.inputs[i].default_value = value``, skipped if already there, and for Math and
    Combine XYZ nodes written without Blender's node-tree update: an RNA write updates the whole
    tree, 0.1-0.2 ms in a 100-node pattern, while ``foreach_set`` does not (1-2 us). Whoever builds
    the tree tags it once when done (:func:`finish_tree`)."""
    inputs = node.inputs
    if node.bl_idname in _FLOAT_INPUTS:
        values = [sock.default_value for sock in inputs]
        if values[i] != value:
            values[i] = value
            inputs.foreach_set("default_value", values)
    else:
        write_socket(inputs[i], value)


def write_socket(sock, value) -> None:
    """``sock.default_value = value``, skipped if already there; a vector/colour (tuple) is
    written without the node-tree update of an RNA write (see :func:`_write_float`)."""
    if isinstance(value, tuple):
        if tuple(sock.default_value) != value:
            sock.default_value.foreach_set(value)
    elif sock.default_value != value:
        sock.default_value = value


def finish_tree(nt) -> None:
    """Tag a node tree built with :class:`Nodes` for update: the value writes above skip it, and
    Cycles (persistent data) syncs a shader only when its tree is tagged."""
    nt.update_tag()


class _RecordingNodes:
    """``nt.nodes`` that remembers the name of every node it creates, in order."""

    def __init__(self, nodes):
        self._nodes, self.created = nodes, []

    def new(self, kind):
        node = self._nodes.new(kind)
        self.created.append(node)
        return node

    def __iter__(self):
        return iter(self._nodes)

    def __getattr__(self, name):
        return getattr(self._nodes, name)


class _ReplayNodes(_RecordingNodes):
    """``nt.nodes`` of a copied template: ``new`` hands out the copy's nodes in creation order."""

    def __init__(self, nodes, names):
        super().__init__(nodes)
        self._order = iter(names)
        # one pass over the copy: a lookup by name in a bpy collection scans it (~0.17 ms each)
        self._by_name = {node.name: node for node in nodes}

    def new(self, kind):
        node = self._by_name[next(self._order)]
        if node.bl_idname != kind:
            raise RuntimeError(f"material template out of step: {node.name} is {node.bl_idname}, not {kind}")
        return node


class _NoLinks:
    def new(self, *_args, **_kw):
        return None


class TreeProxy:
    """A node tree seen through a recorder (first build of a material structure) or a replayer.

    Building a pattern material costs ~100 ``nodes.new``/``links.new`` calls (30-60 ms of Python
    each material). Materials of one family have the same graph and differ only in constants, so
    the first one is kept as a template; later ones are ``copy()``-ed from it (one C call) and the
    same builder is replayed on the copy with links switched off: it only sets the constants.
    """

    def __init__(self, nt, names: list[str] | None = None):
        self._nt = nt
        if names is None:
            self.nodes, self.links = _RecordingNodes(nt.nodes), nt.links
        else:
            self.nodes, self.links = _ReplayNodes(nt.nodes, names), _NoLinks()

    @property
    def names(self) -> list[str]:
        """Names of the created nodes in creation order (read after any renaming)."""
        return [node.name for node in self.nodes.created]


class Nodes:
    """A tiny builder for shader math: arguments are floats or output sockets."""

    def __init__(self, nt):
        self.nt = nt

    def _in(self, node, i, value):
        # Only what changes is written, and without a tree update (_write_float): replays of a
        # template (TreeProxy) find most values already there.
        if isinstance(value, int | float):
            _write_float(node, i, float(value))
        elif not isinstance(self.nt.links, _NoLinks):
            self.nt.links.new(value, node.inputs[i])

    def math(self, op: str, a, b=0.0, c=0.0, clamp: bool = False):
        n = self.nt.nodes.new("ShaderNodeMath")
        if n.operation != op:
            n.operation = op
        if n.use_clamp != clamp:
            n.use_clamp = clamp
        for i, v in enumerate((a, b, c)):
            if i == 2 and op not in _TERNARY:
                continue
            self._in(n, i, v)
        return n.outputs[0]

    def add(self, a, b):
        return self.math("ADD", a, b)

    def sub(self, a, b):
        return self.math("SUBTRACT", a, b)

    def mul(self, a, b):
        return self.math("MULTIPLY", a, b)

    def mad(self, a, b, c):  # a * b + c
        return self.math("MULTIPLY_ADD", a, b, c)

    def mix(self, a, b, t):  # a + (b - a) * t
        return self.mad(self.sub(b, a), t, a)

    def smooth(self, lo: float, hi: float, x):
        n = self.nt.nodes.new("ShaderNodeMapRange")
        set_attr(n, "interpolation_type", "SMOOTHSTEP")
        self._in(n, 0, x)
        for i, value in ((1, lo), (2, hi), (3, 0.0), (4, 1.0)):
            write_socket(n.inputs[i], float(value))
        return n.outputs[0]

    def clamp01(self, x):
        return self.math("ADD", x, 0.0, clamp=True)

    def xyz(self, x, y, z):
        n = self.nt.nodes.new("ShaderNodeCombineXYZ")
        for i, v in enumerate((x, y, z)):
            self._in(n, i, v)
        return n.outputs[0]

    def rgb_mix(self, a, b, t):
        """Linear blend of two colours (sockets or 3-tuples) by the factor ``t``."""
        n = self.nt.nodes.new("ShaderNodeMix")
        set_attr(n, "data_type", "RGBA")
        set_attr(n, "blend_type", "MIX")
        self._in(n, 0, t)
        for idx, col in ((6, a), (7, b)):
            if isinstance(col, tuple):
                write_socket(n.inputs[idx], (*col, 1.0))
            else:
                self.nt.links.new(col, n.inputs[idx])
        return n.outputs[2]

    def rgb_scale(self, col, f):
        """Colour times a scalar factor socket."""
        n = self.nt.nodes.new("ShaderNodeMix")
        set_attr(n, "data_type", "RGBA")
        set_attr(n, "blend_type", "MULTIPLY")
        write_socket(n.inputs[0], 1.0)
        self.nt.links.new(col, n.inputs[6])
        f3 = self.xyz(f, f, f)
        self.nt.links.new(f3, n.inputs[7])
        return n.outputs[2]


class Pattern:
    """Periodic building blocks on the texture plane (u, v in metres, period S)."""

    def __init__(self, nodes: Nodes, uv, m: MaterialSpec):
        self.n = nodes
        sep = nodes.nt.nodes.new("ShaderNodeSeparateXYZ")
        nodes.nt.links.new(uv, sep.inputs[0])
        self.u, self.v = sep.outputs[0], sep.outputs[1]
        self.S = float(m.pattern_period_m)
        self.F = float(m.pattern_scale_m)
        self.m = m
        self._k = 0
        self._torus = {}

    def _offset(self) -> float:
        """A per-call constant in 0..1000 from the material seed (decorrelates noise layers)."""
        self._k += 1
        return float((self.m.pattern_seed * 0.6180339887 + self._k * 97.531) % 1000.0)

    def vmath(self, op: str, a, b):
        """Vector Math node; ``b`` is a socket or a 3-tuple."""
        node = self.n.nt.nodes.new("ShaderNodeVectorMath")
        set_attr(node, "operation", op)
        self.n.nt.links.new(a, node.inputs[0])
        if isinstance(b, tuple):
            write_socket(node.inputs[1], b)
        else:
            self.n.nt.links.new(b, node.inputs[1])
        return node.outputs[0]

    def torus(self, au: float, av: float):
        """(xyz socket, w socket) of the 4D torus point for stretch factors (au along u, av along v)."""
        key = (au, av)
        if key not in self._torus:
            n, S = self.n, self.S
            if "angles" not in self._torus:
                tu, tv = n.mul(self.u, TWO_PI / S), n.mul(self.v, TWO_PI / S)
                sines = n.nt.nodes.new("ShaderNodeVectorMath")
                sines.operation = "SINE"
                n.nt.links.new(n.xyz(tu, n.add(tu, math.pi / 2), tv), sines.inputs[0])
                # (sin u, cos u, sin v) and cos v
                self._torus["angles"] = (sines.outputs[0], n.math("COSINE", tv))
            sines, cos_v = self._torus["angles"]
            ru, rv = au * S / TWO_PI, av * S / TWO_PI
            self._torus[key] = (self.vmath("MULTIPLY", sines, (ru, ru, rv)), n.mul(cos_v, rv))
        return self._torus[key]

    def noise(self, feature_m: float, detail: float = 2.0, au: float = 1.0, av: float = 1.0, rough=0.5):
        """Periodic Perlin fBm (0..1, mean 0.5) with features of ``feature_m`` metres; ``au``/``av``
        > 1 compress it along u/v (streaks along the other axis)."""
        n = self.n
        xyz, w = self.torus(au, av)
        off = self._offset()
        node = n.nt.nodes.new("ShaderNodeTexNoise")
        set_attr(node, "noise_dimensions", "4D")
        n.nt.links.new(self.vmath("ADD", xyz, (off, off * 0.37, off * 0.53)), node.inputs["Vector"])
        n.nt.links.new(n.add(w, off * 0.71), node.inputs["W"])
        inputs = node.inputs
        write_socket(inputs["Scale"], 1.0 / max(feature_m, 1e-6))
        write_socket(inputs["Detail"], float(min(detail, MAX_DETAIL)))
        write_socket(inputs["Roughness"], float(rough))
        return node.outputs["Fac"]

    def grid(self, cols: int, rows: int, shift: float = 0.0):
        """Cells of S/cols x S/rows metres, odd rows shifted by ``shift`` cells. Returns
        (cell id 0..1 random per cell, edge distance in metres, fx 0..1 across the cell)."""
        n = self.n
        cw, ch = self.S / cols, self.S / rows
        gy = n.mul(self.v, 1.0 / ch)
        iy = n.math("FLOOR", gy)
        odd = n.math("FLOORED_MODULO", iy, 2.0)
        gx = n.add(n.mul(self.u, 1.0 / cw), n.mul(odd, shift))
        ix = n.math("FLOOR", gx)
        fx, fy = n.math("FRACT", gx), n.math("FRACT", gy)
        ex = n.mul(n.math("MINIMUM", fx, n.sub(1.0, fx)), cw)
        ey = n.mul(n.math("MINIMUM", fy, n.sub(1.0, fy)), ch)
        edge = n.math("MINIMUM", ex, ey)
        white = n.nt.nodes.new("ShaderNodeTexWhiteNoise")
        white.noise_dimensions = "3D"
        cx, cy = n.math("FLOORED_MODULO", ix, float(cols)), n.math("FLOORED_MODULO", iy, float(rows))
        n.nt.links.new(n.xyz(cx, cy, float(self.m.pattern_seed % 9973)), white.inputs["Vector"])
        return white.outputs["Value"], edge, fx

    def stripes(self, coord, period_m: float):
        """0..1 sawtooth along ``coord`` with the given period (periodic in S if S/period is whole)."""
        return self.n.math("FRACT", self.n.mul(coord, 1.0 / period_m))

    def wrapped(self, coord):
        """``coord`` folded to [-S/2, S/2)."""
        n = self.n
        return n.sub(coord, n.mul(n.math("ROUND", n.mul(coord, 1.0 / self.S)), self.S))


def _count(S: float, size: float, even: bool = False) -> int:
    k = max(1, round(S / max(size, 1e-6)))
    return k + (k % 2) if even else k


class Texture(NamedTuple):
    """What a family builds (node sockets, or a constant): most return only the first three."""

    mask: object
    """0..1: the secondary surface (latewood, grout, mortar, ink...)."""
    height: object
    """0..1: the relief."""
    tone: object
    """Per-cell brightness offset in units of the variation (-0.5..0.5: +-half the variation;
    wood's boards -1..1), or 0."""
    grime: object = None
    """0..1: dirt in joints, darkening both bands by :data:`JOINT_GRIME` (wood)."""
    block_color: object = None
    """Colour of printed blocks (print), under the ink of ``mask``."""
    block: object = None
    """0..1: where the printed blocks are (print): dye inks, NIR-transparent."""


WOOD_JOINT_M = (0.0008, 0.002)
"""Distance from a board's edge (m) over which its joint fades in: a joint band of 1.6-4 mm, the
two boards' micro-bevels and the gap between them (flooring, panelling, furniture boards)."""
JOINT_GRIME = 0.55
"""How much darker the joint is than the board, both bands (0..1): dust and finish collect in the
groove. Without it the joints, a latewood-coloured millimetre, vanished at room distances: wood
floors read as one brown surface with no Canny edge inside (tools/measure_flatness.py)."""


def nir_range(pattern: str, nir: float, secondary_nir: float, variation: float) -> tuple[float, float]:
    """The range (0..1) a textured material's NIR reflectance stays in: between its two surfaces,
    each darkened or brightened by up to ``variation``, and for wood down to its dusty joints
    (``JOINT_GRIME``)."""
    lo = min(nir, secondary_nir) * (1.0 - variation)
    if pattern == "wood":
        lo *= 1.0 - JOINT_GRIME
    return lo, min(1.0, max(nir, secondary_nir) * (1.0 + variation))


def _wood(p: Pattern):
    n = p.n
    cols, rows = _count(p.S, p.F), _count(p.S, p.F * 8, even=True)
    cell, edge, _ = p.grid(cols, rows, shift=0.5)
    grain = p.noise(p.F * 1.5, detail=3.0, au=14.0, av=1.0)
    rings = n.math("FRACT", n.add(n.mul(grain, 9.0), n.mul(cell, 7.0)))
    late = n.smooth(0.55, 0.95, rings)
    gap = n.sub(1.0, n.smooth(0.0006, 0.0016, edge))
    mask = n.math("MAXIMUM", n.mul(late, 0.8), gap)
    grime = n.sub(1.0, n.smooth(*WOOD_JOINT_M, edge))
    # boards cut from different trees differ in tone: the full +-variation per board, not half
    return Texture(mask, n.sub(1.0, n.mul(gap, 1.0)), n.mul(n.sub(cell, 0.5), 2.0), grime=grime)


def _tiles(p: Pattern, gap_m: float | None = None):
    n = p.n
    k = _count(p.S, p.F)
    cell, edge, _ = p.grid(k, k)
    g = gap_m if gap_m is not None else max(0.002, 0.02 * p.S / k)
    grout = n.sub(1.0, n.smooth(g * 0.5, g * 0.5 + 0.0015, edge))
    speck = p.noise(p.F * 0.3, detail=3.0)
    return grout, n.sub(1.0, grout), n.add(n.mul(n.sub(cell, 0.5), 0.6), n.mul(n.sub(speck, 0.5), 0.6))


def _brick(p: Pattern):
    n = p.n
    cols, rows = _count(p.S, p.F), _count(p.S, p.F * 0.34, even=True)
    cell, edge, _ = p.grid(cols, rows, shift=0.5)
    mortar = n.sub(1.0, n.smooth(0.004, 0.007, edge))
    rough = p.noise(p.F * 0.15, detail=3.0)
    h = n.mul(n.sub(1.0, mortar), n.add(0.8, n.mul(rough, 0.2)))
    return mortar, h, n.add(n.sub(cell, 0.5), n.mul(n.sub(rough, 0.5), 0.5))


def _blotchy(p: Pattern, lo: float, hi: float, pores: float):
    n = p.n
    blot = p.noise(p.F, detail=4.0)
    fine = p.noise(max(p.F * 0.02, 0.0015), detail=2.0)
    mask = n.math("MAXIMUM", n.smooth(lo, hi, blot), n.mul(n.smooth(0.68, 0.75, fine), pores))
    return mask, fine, n.sub(blot, 0.5)


def _concrete(p: Pattern):
    return _blotchy(p, 0.45, 0.75, 1.0)


def _plaster(p: Pattern):
    n = p.n
    mask, fine, tone = _blotchy(p, 0.35, 0.8, 0.3)
    roller = p.noise(p.F * 0.5, detail=1.0, au=1.0, av=6.0)
    return mask, n.mix(fine, roller, 0.5), tone


def _weave(p: Pattern, pile: bool):
    n = p.n
    if pile:  # carpet: tufts and a mottled pile
        tuft = p.noise(p.F, detail=2.0)
        mottle = p.noise(p.F * 20.0, detail=3.0)
        return n.smooth(0.35, 0.7, n.mix(tuft, mottle, 0.5)), tuft, n.sub(mottle, 0.5)
    su, sv = p.stripes(p.u, p.F), p.stripes(p.v, p.F)
    warp = n.math("SINE", n.mul(su, math.pi))
    weft = n.math("SINE", n.mul(sv, math.pi))
    cells = n.add(n.math("FLOOR", n.mul(p.u, 1.0 / p.F)), n.math("FLOOR", n.mul(p.v, 1.0 / p.F)))
    over = n.math("GREATER_THAN", n.math("FRACT", n.mul(cells, 0.5)), 0.25)  # checkerboard over/under
    h = n.mix(warp, weft, over)
    slub = p.noise(p.F * 30.0, detail=2.0, au=1.0, av=8.0)
    return n.mul(n.sub(1.0, h), 0.7), h, n.sub(slub, 0.5)


def _leather(p: Pattern):
    n = p.n
    a = p.noise(p.F, detail=2.0)
    ridge = n.sub(1.0, n.math("ABSOLUTE", n.sub(n.mul(a, 2.0), 1.0)))
    crease = n.smooth(0.82, 0.97, ridge)
    stain = p.noise(p.F * 30.0, detail=2.0)
    return crease, n.sub(1.0, crease), n.sub(stain, 0.5)


def _fibres(p: Pattern, strength: float):
    n = p.n
    fib = p.noise(max(p.F * 0.05, 0.0008), detail=3.0, au=3.0, av=1.0)
    blot = p.noise(p.F, detail=2.0)
    return n.mul(n.smooth(0.4, 0.7, fib), strength), fib, n.sub(blot, 0.5)


def _print(p: Pattern):
    """Blocks of colour and lines of black text (the text is the mask)."""
    n = p.n
    cols, rows = _count(p.S, p.F * 2.0), _count(p.S, p.F)
    cell, edge, fx = p.grid(cols, rows)
    kind = cell  # <0.3 colour block, 0.3..0.8 text, else blank
    block = n.mul(n.math("LESS_THAN", kind, 0.3), n.smooth(0.002, 0.004, edge))
    line_h = p.S / rows / 7.0
    line = n.math("LESS_THAN", p.stripes(p.v, line_h), 0.55)
    word = n.math("GREATER_THAN", p.noise(line_h * 1.5, detail=1.0, au=1.0, av=0.2), 0.42)
    in_text = n.mul(n.math("GREATER_THAN", kind, 0.3), n.math("LESS_THAN", kind, 0.8))
    text = n.mul(n.mul(n.mul(line, word), in_text), n.smooth(0.004, 0.006, edge))
    text = n.mul(text, n.math("LESS_THAN", fx, n.add(0.5, n.mul(cell, 0.5))))
    hue = n.math("FRACT", n.mul(cell, 7.31))
    hsv = n.nt.nodes.new("ShaderNodeCombineColor")
    hsv.mode = "HSV"
    n.nt.links.new(hue, hsv.inputs[0])
    hsv.inputs[1].default_value, hsv.inputs[2].default_value = 0.75, 0.6
    return Texture(text, n.sub(1.0, text), 0.0, block_color=hsv.outputs[0], block=block)


def _marble(p: Pattern):
    n = p.n
    turb = p.noise(p.F, detail=5.0)
    k = _count(p.S, p.F * 2.0)
    vein = n.math("SINE", n.mul(n.add(n.mul(p.u, k / p.S), n.mul(turb, 3.0)), TWO_PI))
    veins = n.smooth(0.88, 0.99, n.sub(1.0, n.math("ABSOLUTE", vein)))
    cloud = p.noise(p.F * 0.5, detail=3.0)
    return n.math("MAXIMUM", veins, n.mul(n.smooth(0.6, 0.8, cloud), 0.4)), cloud, n.sub(cloud, 0.5)


def _scratches(p: Pattern, wear):
    """Fine scratch lines (thin ridges of a strongly anisotropic noise) on a share ``wear``."""
    n = p.n
    s = p.noise(p.F, detail=1.0, au=25.0, av=0.5)
    ridge = n.sub(1.0, n.math("ABSOLUTE", n.sub(n.mul(s, 2.0), 1.0)))
    sel = n.smooth(0.6, 0.75, p.noise(p.F * 3.0, detail=1.0))
    return n.mul(n.mul(n.smooth(0.93, 0.99, ridge), sel), min(1.0, wear * 2.0))


def _brushed(p: Pattern):
    n = p.n
    streak = p.noise(p.F * 0.3, detail=3.0, au=1.0, av=0.02 / max(p.F, 1e-3) + 0.1)
    return n.mul(n.smooth(0.35, 0.7, streak), 0.8), streak, n.sub(streak, 0.5)


def _painted_metal(p: Pattern):
    n = p.n
    chips = n.smooth(1.0 - 0.25 * p.m.wear, 1.02 - 0.25 * p.m.wear, p.noise(p.F, detail=4.0))
    mask = n.math("MAXIMUM", chips, _scratches(p, p.m.wear))
    orange = p.noise(0.003, detail=1.0)
    return mask, n.mix(orange, n.sub(1.0, chips), 0.5), n.sub(orange, 0.5)


def _plastic(p: Pattern):
    n = p.n
    dust = n.mul(n.smooth(0.5, 0.8, p.noise(p.F * 4.0, detail=3.0)), 0.5 * p.m.wear)
    prints = n.mul(n.smooth(0.6, 0.75, p.noise(p.F * 0.3, detail=1.0, au=3.0)), 0.4 * p.m.wear)
    mask = n.math("MAXIMUM", n.math("MAXIMUM", dust, prints), _scratches(p, p.m.wear))
    return mask, n.sub(1.0, mask), 0.0


def _asphalt(p: Pattern):
    n = p.n
    grit = p.noise(p.F, detail=2.0)
    stone = n.smooth(0.62, 0.7, grit)
    patch = p.noise(1.5, detail=3.0)
    line = n.sub(1.0, n.smooth(0.05, 0.065, n.math("ABSOLUTE", p.wrapped(p.u))))
    dash = n.math("LESS_THAN", p.stripes(p.v, p.S / 2.0), 0.4)
    faded = n.math("GREATER_THAN", p.noise(0.05, detail=2.0), 0.55 * p.m.wear)
    marking = n.mul(n.mul(line, dash), faded)
    tone = n.add(n.mul(n.sub(patch, 0.5), 1.0), n.mul(stone, 0.6))
    return marking, n.mix(grit, 1.0, marking), tone


def _pavement(p: Pattern):
    mask, h, tone = _tiles(p, gap_m=0.006)
    n = p.n
    dirt = n.mul(n.smooth(0.55, 0.8, p.noise(p.F * 1.5, detail=3.0)), p.m.wear)
    return n.math("MAXIMUM", mask, n.mul(dirt, 0.6)), h, tone


def _foliage(p: Pattern):
    n = p.n
    leaf = p.noise(p.F, detail=3.0, rough=0.6)
    clump = p.noise(p.F * 5.0, detail=2.0)
    gaps = n.smooth(0.35, 0.6, n.mix(leaf, clump, 0.3))
    return n.sub(1.0, gaps), leaf, n.sub(clump, 0.5)


FAMILIES = {
    "wood": _wood,
    "tiles": _tiles,
    "brick": _brick,
    "concrete": _concrete,
    "plaster": _plaster,
    "fabric": lambda p: _weave(p, pile=False),
    "carpet": lambda p: _weave(p, pile=True),
    "leather": _leather,
    "paper": lambda p: _fibres(p, 0.3),
    "cardboard": lambda p: _fibres(p, 0.8),
    "print": _print,
    "marble": _marble,
    "brushed_metal": _brushed,
    "painted_metal": _painted_metal,
    "plastic": _plastic,
    "asphalt": _asphalt,
    "pavement": _pavement,
    "foliage": _foliage,
}
"""Pattern family -> node builder (every family of ``scenes.materials.PATTERNS`` except ``none``)."""


def pattern_sockets(nt, uv, m: MaterialSpec):
    """Build ``m``'s texture in ``nt`` from the coordinate socket ``uv`` (x, y = u, v metres).

    Returns ``(color, roughness, nir, height)`` output sockets: linear RGB, 0..1, 0..1, 0..1.
    """
    if m.pattern not in FAMILIES:
        valid = ", ".join(FAMILIES)
        raise ConfigError(f"material {m.name}: unknown pattern {m.pattern!r} (valid: {valid}, none)")
    n = Nodes(nt)
    p = Pattern(n, uv, m)
    out = Texture(*FAMILIES[m.pattern](p))
    mask, height, tone = out.mask, out.height, out.tone
    mask = n.clamp01(mask)
    low = p.noise(min(p.S / 2.0, max(p.F * 4.0, 0.3)), detail=0.0)
    # relative variation in [-variation, variation]: low-frequency stains plus the per-cell tone
    var = n.math("MULTIPLY", n.add(n.sub(low, 0.5), n.mul(tone, 0.5)), 2.0)
    var = n.mul(n.math("MINIMUM", n.math("MAXIMUM", var, -1.0), 1.0), float(m.variation))
    color = n.rgb_mix(tuple(m.base_color), tuple(m.secondary_color), mask)
    nir = n.mix(float(m.nir_reflectance), float(m.secondary_nir), mask)
    if out.block is not None:  # printed colour blocks: dye inks, NIR-transparent (scenes/materials.py)
        base_print = n.rgb_mix(tuple(m.base_color), out.block_color, out.block)
        color = n.rgb_mix(base_print, tuple(m.secondary_color), mask)
        paper_nir = n.mix(float(m.nir_reflectance), 0.92 * m.nir_reflectance, out.block)
        nir = n.mix(paper_nir, float(m.secondary_nir), mask)
    if out.grime is not None:  # dirt in joints darkens both bands
        dirt = n.sub(1.0, n.mul(n.clamp01(out.grime), JOINT_GRIME))
        color, nir = n.rgb_scale(color, dirt), n.mul(nir, dirt)
    color = n.rgb_scale(color, n.add(1.0, var))
    # Stains, wear and the per-cell tone change how much of the substance is there, which darkens
    # or brightens both bands alike: the NIR reflectance takes the colour's relative variation.
    nir = n.clamp01(n.mul(nir, n.add(1.0, var)))
    rough = n.clamp01(n.add(n.mix(float(m.roughness), float(m.secondary_roughness), mask), n.mul(var, 0.3)))
    return color, rough, nir, n.clamp01(height)


# --------------------------------------------------------------------------- image textures (assets.textures)

NORMAL_MAP_NODE = "dtof_normal_map"
"""Name of the Normal Map node of an image-textured material (off in the ground-truth render)."""


def _image(path: str, colorspace: str):
    """The Blender image of ``path`` in ``colorspace`` (``sRGB`` or ``Non-Color``), loaded once per scene."""
    import bpy

    name = f"dtof_tex_{colorspace}_{path}"
    img = bpy.data.images.get(name)
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)
        img.name = name
        img.colorspace_settings.name = colorspace
    if img.size[0] == 0 or img.size[1] == 0:
        raise FrameError(f"{path}: Blender cannot read this image (size 0x0)")
    return img


def _image_node(nt, coord, path: str, colorspace: str):
    node = nt.nodes.new("ShaderNodeTexImage")
    node.image = _image(path, colorspace)
    node.extension = "REPEAT"
    node.interpolation = "Linear"
    nt.links.new(coord, node.inputs["Vector"])
    return node


def _grey(nt, color):
    bw = nt.nodes.new("ShaderNodeRGBToBW")
    nt.links.new(color, bw.inputs[0])
    return bw.outputs[0]


def _image_coord(nt, uv, m: MaterialSpec):
    """The texture-set coordinate: ``dtof_uv`` (metres) / ``pattern_period_m`` (one image = one period)."""
    scale = nt.nodes.new("ShaderNodeVectorMath")
    scale.operation = "SCALE"
    nt.links.new(uv, scale.inputs[0])
    scale.inputs["Scale"].default_value = 1.0 / m.pattern_period_m
    return scale.outputs["Vector"]


def image_sockets(nt, uv, m: MaterialSpec):
    """``(color, roughness, nir, height)`` sockets of a texture-set material (``pattern == "image"``),
    like :func:`pattern_sockets`: the colour map (sRGB -> linear), the roughness map (else the
    constant), NIR = clip(a + b * luminance(colour)) with ``(a, b) = m.texture_nir``
    (``scenes.materials.VISIBLE_TO_NIR``; Blender's RGB-to-BW is the Rec.709 luminance of the
    scene-linear colour) and the displacement map (else 0.5)."""
    n = Nodes(nt)
    coord = _image_coord(nt, uv, m)
    color = _image_node(nt, coord, m.texture_color, "sRGB").outputs["Color"]
    a, b = m.texture_nir
    nir = n.clamp01(n.mad(_grey(nt, color), float(b), float(a)))
    if m.texture_roughness:
        rough = n.clamp01(
            _grey(nt, _image_node(nt, coord, m.texture_roughness, "Non-Color").outputs["Color"])
        )
    else:
        rough = n.clamp01(float(m.roughness))
    if m.texture_displacement:
        height = n.clamp01(
            _grey(nt, _image_node(nt, coord, m.texture_displacement, "Non-Color").outputs["Color"])
        )
    else:
        height = n.clamp01(0.5)
    return color, rough, nir, height


def image_normal(nt, uv, m: MaterialSpec):
    """The shading-normal socket of the texture set's normal map (tangent space of ``dtof_uv``;
    DirectX maps get their green channel flipped), in a node named :data:`NORMAL_MAP_NODE`."""
    col = _image_node(nt, _image_coord(nt, uv, m), m.texture_normal, "Non-Color").outputs["Color"]
    if m.texture_normal_convention == "dx":
        flip = nt.nodes.new("ShaderNodeVectorMath")
        flip.operation = "MULTIPLY_ADD"
        nt.links.new(col, flip.inputs[0])
        flip.inputs[1].default_value = (1.0, -1.0, 1.0)
        flip.inputs[2].default_value = (0.0, 1.0, 0.0)
        col = flip.outputs["Vector"]
    node = nt.nodes.new("ShaderNodeNormalMap")
    node.name = NORMAL_MAP_NODE
    node.space = "TANGENT"
    node.uv_map = UV_MAP
    nt.links.new(col, node.inputs["Color"])
    node.inputs["Strength"].default_value = float(m.bump)
    return node.outputs["Normal"]
