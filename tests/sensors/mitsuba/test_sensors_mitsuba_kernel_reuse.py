"""Frames of a dataset share their compiled kernels (issue 30): a frame's scene is rebuilt in the
layout of ``sensors.mitsuba.layout`` (BSDF slots, renumbered meshes, pads), which renders exactly
what the export says, and a later frame with other parts, materials and values runs the kernels an
earlier one compiled."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

WIDTH, HEIGHT = 64, 48


def _quad(centre, u_axis, v_axis):
    c, u, v = (np.asarray(a, float) for a in (centre, u_axis, v_axis))
    return np.array([c - u - v, c + u - v, c + u + v, c - u + v])


def _write_ply(path: Path, corners: np.ndarray, normals: bool) -> None:
    """A quad as two triangles, with texture coordinates and, when ``normals``, vertex normals."""
    n = np.cross(corners[1] - corners[0], corners[3] - corners[0])
    n /= np.linalg.norm(n)
    uv = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)  # the texture repeats twice
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals else []) + ["u", "v"]
    rows = [np.r_[p, n if normals else [], t] for p, t in zip(corners, uv)]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex 4\n{''.join(f'property float {p}' + chr(10) for p in props)}"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(np.asarray(rows, "<f4").tobytes())
        for tri in ((0, 1, 2), (0, 2, 3)):
            f.write(struct.pack("<B3i", 3, *tri))


def studio_like_frame(root: Path, index: int, parts: int, lamps: int, seed: int) -> Path:
    """A frame folder shaped like the studio's export: a room of PLY quads (walls and floor) with
    ``parts`` panels in it, on textured paints (8-bit NIR bitmaps), plain paints and textured rough
    metal, each panel its own material; a sky, a sun and ``lamps`` point lamps."""
    rng = np.random.default_rng(seed)
    frame = root / f"{index:06d}"
    (frame / "scene" / "meshes").mkdir(parents=True)
    (frame / "scene" / "textures").mkdir()
    # camera at the origin looking along +z (OpenCV axes), yawed per frame (the laser's axes are
    # then other numbers: they must reach the kernels as inputs), the room around it
    yaw = np.radians(4.0 * index - 3.0)
    wfc = np.eye(4)
    wfc[:3, :3] = [[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]]
    K = [[52.0, 0, WIDTH / 2 - 0.5], [0, 52.0, HEIGHT / 2 - 0.5], [0, 0, 1]]
    (frame / "camera.json").write_text(
        json.dumps({"K": K, "width": WIDTH, "height": HEIGHT, "world_from_camera": wfc.tolist()})
    )
    bsdfs, shapes = [], []

    def texture(name):
        img = rng.integers(40, 220, size=(16, 16), dtype=np.uint8)
        cv2.imwrite(str(frame / "scene" / "textures" / f"{name}.png"), img)
        return (
            f'<texture type="bitmap" name="{{}}"><string name="filename" value="textures/{name}.png"/>'
            '<boolean name="raw" value="true"/><string name="wrap_mode" value="repeat"/></texture>'
        )

    def material(i, kind):
        name = f"m{i:03d}"
        if kind == "paint":
            body = texture(name).format("reflectance")
            bsdfs.append(f'<bsdf type="diffuse" id="{name}">{body}</bsdf>')
        elif kind == "plain":
            rho = f'<float name="reflectance" value="{rng.uniform(0.2, 0.8):.6f}"/>'
            bsdfs.append(f'<bsdf type="diffuse" id="{name}">{rho}</bsdf>')
        else:
            body = texture(name).format("specular_reflectance")
            bsdfs.append(
                f'<bsdf type="roughconductor" id="{name}"><string name="material" value="none"/>{body}'
                f'<float name="alpha" value="{rng.uniform(0.05, 0.4):.6f}"/></bsdf>'
            )
        return name

    def shape(name, corners, mat, normals):
        _write_ply(frame / "scene" / "meshes" / f"{name}.ply", corners, normals)
        shapes.append(
            f'<shape type="ply" id="{name}"><string name="filename" value="meshes/{name}.ply"/>'
            f'<boolean name="face_normals" value="{str(not normals).lower()}"/><ref id="{mat}"/></shape>'
        )

    walls = material(0, "paint")
    floor = material(1, "plain")
    shape("back", _quad([0, 0, 4.0], [-3, 0, 0], [0, 2, 0]), walls, True)  # facing the camera
    shape("left", _quad([-3, 0, 2.0], [0, 0, 2], [0, 2, 0]), walls, True)
    shape("floor", _quad([0, 1.5, 2.0], [3, 0, 0], [0, 0, 2]), floor, False)
    kinds = ["paint", "plain", "metal"]
    for k in range(parts):
        mat = material(2 + k, kinds[k % 3])
        x, y, z = rng.uniform(-1.2, 1.2), rng.uniform(-0.8, 0.8), rng.uniform(2.0, 3.5)
        shape(f"part{k:02d}", _quad([x, y, z], [-0.25, 0, 0], [0, 0.25, 0]), mat, k % 2 == 0)
    emitters = [
        '<emitter type="constant" id="sky"><float name="radiance" value="0.02"/></emitter>',
        '<emitter type="directional" id="sun"><vector name="direction" x="0.3" y="0.9" z="0.2"/>'
        f'<float name="irradiance" value="{rng.uniform(0.3, 0.8):.6f}"/></emitter>',
    ]
    for k in range(lamps):
        p = rng.uniform([-2, -1.5, 1], [2, -1, 3.5])
        emitters.append(
            f'<emitter type="point" id="lamp{k}"><point name="position" x="{p[0]:.4f}" y="{p[1]:.4f}" '
            f'z="{p[2]:.4f}"/><float name="intensity" value="0.002"/></emitter>'
        )
    xml = '<scene version="3.0.0">\n' + "\n".join(bsdfs + shapes + emitters) + "\n</scene>\n"
    (frame / "scene" / "scene.xml").write_text(xml)
    return frame


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    root = tmp_path_factory.mktemp("reuse")
    # other numbers of parts (hence of materials and merged meshes), other values, same lamps
    return [studio_like_frame(root, i, parts, lamps=2, seed=10 + i) for i, parts in enumerate((9, 7, 5))]


def _settings(mode="transient"):
    from sensors.mitsuba.settings import RenderSettings

    return RenderSettings(mode=mode, spp=4, subpixels=4)


def _returns(mi, frame, shapes, ambient, mode="transient"):
    from frameio import load_frame
    from sensors.mitsuba.returns import render_returns
    from sensors.preset import resolve_preset

    camera = load_frame(frame, fields=())
    return render_returns(
        shapes,
        resolve_preset("vl53l5cx_8x8"),
        camera.world_from_camera,
        _settings(mode),
        ambient_scene=ambient,
    )


@pytest.mark.parametrize("mode", ["transient", "ray"])
def test_later_frames_run_the_kernels_the_first_frames_compiled(mi, frames, mode):
    """The third frame (5 parts on 5 materials, against 9 and 7 before, other values, the camera and
    laser turned) launches only kernels that are in Dr.Jit's cache, in both render modes. Loaded
    as exported, every frame compiles its own: the loader numbers the merged meshes after the parts
    it read, each frame has its own BSDF count, and the laser's pose was a literal of the code."""
    import drjit as dr

    from sensors.mitsuba import rig
    from sensors.preset import resolve_preset

    band = resolve_preset("vl53l5cx_8x8").budget
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        for frame in frames:
            dr.kernel_history()  # drop what came before
            shapes, ambient = rig.load_frame_scene(
                rig.frame_scene_path(frame), band.wavelength_m, band.filter_bandwidth_m
            )
            returns = _returns(mi, frame, shapes, ambient, mode)
            launched = [k for k in dr.kernel_history() if k.get("type") == dr.KernelType.JIT]
            del shapes, ambient
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    big = [k for k in launched if (k.get("operation_count") or 0) > 1000]  # path tracers, ray caster, probe
    assert len(big) >= 2, "the returns and ambient kernels did not run: the check would say nothing"
    assert all(k["cache_hit"] for k in big), [k["hash"] for k in big if not k["cache_hit"]]
    assert returns.transient.sum() > 0 and returns.ambient_radiance.sum() > 0


def test_the_shared_layout_renders_the_scene_as_exported(mi, frames):
    """Transient, ambient radiance, hit fraction and reflectance of each frame equal those of the
    scene loaded as it is exported (``rig.load_scene_shapes`` / ``rig.load_ambient_scene``): the
    slots hold each frame's own values, the copies its own buffers. Same process and thread count;
    the tolerance covers the order of the film's atomic additions."""
    from sensors.mitsuba import rig
    from sensors.preset import resolve_preset

    band = resolve_preset("vl53l5cx_8x8").budget
    for frame in frames[:2]:
        xml = rig.frame_scene_path(frame)
        plain = _returns(
            mi,
            frame,
            rig.load_scene_shapes(xml),
            rig.load_ambient_scene(xml, band.wavelength_m, band.filter_bandwidth_m),
        )
        shapes, ambient = rig.load_frame_scene(xml, band.wavelength_m, band.filter_bandwidth_m)
        shared = _returns(mi, frame, shapes, ambient)
        del shapes, ambient
        assert plain.transient.sum() > 0 and plain.ambient_radiance.sum() > 0
        for name in ("transient", "ambient_radiance", "hit_fraction", "reflectance", "first_range_m"):
            a, b = getattr(plain, name), getattr(shared, name)
            np.testing.assert_allclose(
                b, a, rtol=1e-5, atol=1e-6 * np.abs(a).max(), err_msg=f"{frame.name} {name}"
            )


def test_shapes_of_an_older_load_are_refused(mi, frames):
    """A load gives the shared BSDF slots its frame's values, so the shapes of the load before it
    would render with them: they are refused with a message that says why."""
    from sensors.mitsuba import rig

    old, _ = rig.load_frame_scene(rig.frame_scene_path(frames[0]), 940e-9, 20e-9, ambient=False)
    current, _ = rig.load_frame_scene(rig.frame_scene_path(frames[1]), 940e-9, 20e-9, ambient=False)
    with pytest.raises(RuntimeError, match="load the frame again"):
        rig.build_scene(old)
    assert rig.build_scene(current) is not None
