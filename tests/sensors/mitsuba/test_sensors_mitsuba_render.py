"""Mitsuba adapter: transient and ray-mode returns checked against radiometry on analytic scenes."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

C = 299_792_458.0


def _plane(mi, z_m, rho, tilt_deg=0.0, size=4.0, offset_x=0.0):
    """A diffuse square facing the sensor (-z normal) at depth z_m, tilted about the y axis."""
    T = (
        mi.ScalarTransform4f()
        .translate([offset_x, 0.0, z_m])
        .rotate([0, 1, 0], tilt_deg)
        .rotate([1, 0, 0], 180)
        .scale(size / 2)
    )
    return {
        "type": "rectangle",
        "to_world": T,
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": float(rho)}},
    }


def _dot(half_deg=0.5, lit_ratio=4.0):
    """One narrow on-axis footprint and a laser cell ``lit_ratio`` times wider (so the footprint is
    fully lit despite the aperture's penumbra)."""
    from sensors.mitsuba import geometry

    fp = geometry.planar_grid_footprints(1, 1, 2 * half_deg, 2 * half_deg, kind="dots")
    pat = geometry.planar_grid_pattern(1, 1, 2 * half_deg * lit_ratio, 2 * half_deg * lit_ratio)
    return fp, pat


def _scene(mi, shapes, pattern=None, world_from_laser=None, radius=1e-3):
    from sensors.mitsuba import laser

    d = {"type": "scene"}
    for i, s in enumerate(shapes):
        d[f"s{i}"] = s
    if pattern is not None:
        d["laser"] = laser.laser_disk(world_from_laser, pattern, radius_m=radius)
    return mi.load_dict(d)


def test_laser_intensity_matches_numpy_twin_and_integrates_to_one(mi):
    from sensors.mitsuba import geometry, laser

    rng = np.random.default_rng(0)
    fp, spin = geometry.spinning_footprints(
        [-15.0, -1.0, 1.0, 15.0], 1.0, 0.5, azimuth_offsets_deg=[0, 0.3, 0, -0.3]
    )
    for pattern in (
        geometry.flash_pattern(45, 45, 1.1),
        geometry.planar_grid_pattern(3, 4, 60, 48, fill=0.3),
        spin,
    ):
        d = rng.normal(size=(20000, 3))
        if pattern.coords == "planar":
            d[:, 2] = np.abs(d[:, 2]) * 3.0
        # force many directions into lit cells: aim at cell centres with jitter
        ref = pattern.intensity_w_per_sr(d)
        got = laser.intensity(pattern, mi.Vector3f(*[d[:, k].astype(np.float32) for k in range(3)])).numpy()
        np.testing.assert_allclose(got, ref, rtol=2e-4, atol=1e-6 * ref.max())
    # integral of I over all directions is the 1 W emitted (tangent-plane quadrature, dOmega = cos^3 dA)
    m = 800
    g = (np.arange(m) + 0.5) / m * 2.0 - 1.0
    X, Y = np.meshgrid(g * 0.6, g * 0.6)
    d = np.stack([X.ravel(), Y.ravel(), np.ones(X.size)], axis=1)
    cos3 = (1.0 / np.linalg.norm(d, axis=1)) ** 3
    for pattern in (
        geometry.flash_pattern(45, 30, 1.0),
        geometry.planar_grid_pattern(3, 4, 50, 40, fill=0.5),
    ):
        total = np.sum(pattern.intensity_w_per_sr(d) * cos3) * (1.2 / m) ** 2
        assert total == pytest.approx(1.0, rel=0.005)


@pytest.mark.parametrize("mode", ["transient", "ray"])
def test_return_follows_rho_cos_over_r2(mi, mode):
    """Return energy of a narrow footprint = rho/pi * I * cos(theta) / d^2 * Omega (within 2%)."""
    from sensors.mitsuba import raycast, transient

    fp, pat = _dot(0.25)
    omega = fp.solid_angle_sr()[0]
    intensity = pat.intensity_w_per_sr(np.array([[0.0, 0.0, 1.0]]))[0]
    wl = np.eye(4)  # co-located laser (set back 0.1 mm behind its disk)
    bins = transient.TimeBins(400, 50e-12, 0.0)
    measured, expected = [], []
    for d_m, rho, tilt in [
        (1.0, 0.5, 0.0),
        (2.0, 0.5, 0.0),
        (1.5, 0.2, 0.0),
        (1.5, 0.8, 40.0),
        (2.5, 0.5, 60.0),
    ]:
        shape = _plane(mi, d_m, rho, tilt)
        if mode == "transient":
            scene = _scene(mi, [shape], pat, wl, radius=5e-4)
            res = transient.render_transient(scene, fp, np.eye(4), bins, sub=4, spp=16, max_depth=2, seed=1)
            e = res.histogram.sum()
        else:
            scene = _scene(mi, [shape])
            rr = raycast.ray_returns(scene, fp, np.eye(4), wl, pat, sub=8, spp=1)
            e = rr.energy.sum()
        cos_t = np.cos(np.radians(tilt))
        measured.append(e)
        expected.append(rho / np.pi * intensity * cos_t / d_m**2 * omega)
    np.testing.assert_allclose(measured, expected, rtol=0.02)


def test_first_hits_are_ray_returns_surfaces_without_the_radiometry(mi):
    """The transient mode's probe: the same rays' first-hit distance and diffuse reflectance as
    ray mode, and they are the geometry's (a plane at 2 m with rho 0.5 behind a box with 0.7)."""
    from sensors.mitsuba import geometry, raycast

    fp = geometry.planar_grid_footprints(4, 4, 45, 45)
    pat = geometry.flash_pattern(45, 45, 1.1)
    box = {
        "type": "cube",
        "to_world": mi.ScalarTransform4f().translate([0.25, 0.2, 1.2]).scale(0.15),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.7}},
    }
    scene = _scene(mi, [_plane(mi, 2.0, 0.5, size=1.0), box])
    rr = raycast.ray_returns(scene, fp, np.eye(4), np.eye(4), pat, sub=4, spp=2, seed=3)
    range_m, reflectance = raycast.first_hits(scene, fp, np.eye(4), sub=4, spp=2, seed=3)
    np.testing.assert_allclose(range_m, rr.range_m, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(reflectance, rr.reflectance, rtol=1e-6, atol=1e-7)
    hit = range_m > 0
    assert 0.3 < hit.mean() < 1.0  # the 2 m plane does not fill the 45 degree field
    assert set(np.round(reflectance[hit], 4)) == {0.5, 0.7} and np.all(reflectance[~hit] == 0)
    on_plane = hit & (reflectance == 0.5)
    ray = fp.anchor[np.repeat(np.arange(fp.count), 32)]  # footprint centres: z of the hit near 2 m
    assert np.all(
        np.abs(range_m[on_plane] * (ray[on_plane, 2] / np.linalg.norm(ray[on_plane], axis=1)) - 2.0) < 0.1
    )


def test_peak_at_twice_the_distance(mi):
    from sensors.mitsuba import transient

    fp, pat = _dot(0.25)
    bins = transient.TimeBins(200, 100e-12, 0.0)
    for d_m in (0.7, 1.9, 2.6):
        scene = _scene(mi, [_plane(mi, d_m, 0.5)], pat, np.eye(4), radius=5e-4)
        res = transient.render_transient(scene, fp, np.eye(4), bins, sub=2, spp=8, max_depth=2)
        peak = bins.centres_opl_m()[np.argmax(res.histogram[0, 0])]
        assert abs(peak - 2 * d_m) <= bins.width_opl_m


def test_transient_and_ray_modes_agree_on_diffuse_scene(mi):
    """Diffuse wall plus a nearer box seen by a 4x4 flash sensor with a 2 cm baseline."""
    from sensors.mitsuba import geometry, raycast, transient

    fp = geometry.planar_grid_footprints(4, 4, 45, 45)
    pat = geometry.flash_pattern(45, 45, 1.1)
    wl = np.eye(4)
    wl[0, 3] = 0.02
    box = {
        "type": "cube",
        "to_world": mi.ScalarTransform4f().translate([0.25, 0.2, 1.2]).scale(0.15),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.7}},
    }
    shapes = [_plane(mi, 2.0, 0.5), box]
    bins = transient.TimeBins(256, 100e-12, 0.0)
    res = transient.render_transient(
        _scene(mi, shapes, pat, wl), fp, np.eye(4), bins, sub=16, spp=4, max_depth=2
    )
    rr = raycast.ray_returns(_scene(mi, shapes), fp, np.eye(4), wl, pat, sub=16, spp=4, specular_bounce=False)
    h_ray = raycast.bin_returns(rr, bins, fp.grid_shape)
    e_t, e_r = res.histogram.sum(-1), h_ray.sum(-1)
    np.testing.assert_allclose(e_t, e_r, rtol=0.05)
    assert np.all(np.abs(res.histogram.argmax(-1) - h_ray.argmax(-1)) <= 1)


def test_corner_interreflection_needs_depth_three(mi):
    """A concave corner returns light after the direct peak only when max_depth >= 3."""
    from sensors.mitsuba import transient

    fp, pat = _dot(4.0)
    wall = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.8}}
    # two walls meeting at 90 deg along a vertical edge 1.5 m ahead, each at 45 deg to the view
    left = {
        "type": "rectangle",
        "bsdf": wall,
        "to_world": mi.ScalarTransform4f().translate([-0.5, 0, 1.0]).rotate([0, 1, 0], -45).scale(0.7071),
    }
    right = {
        "type": "rectangle",
        "bsdf": wall,
        "to_world": mi.ScalarTransform4f().translate([0.5, 0, 1.0]).rotate([0, 1, 0], 45).scale(0.7071),
    }
    # rectangle normals (+z local) rotated by +-45 deg about y: flip them to face the sensor
    for s in (left, right):
        s["flip_normals"] = True
    bins = transient.TimeBins(300, 50e-12, 0.0)
    h = {}
    for depth in (2, 3):
        scene = _scene(mi, [left, right], pat, np.eye(4), radius=1e-3)
        h[depth] = transient.render_transient(
            scene, fp, np.eye(4), bins, sub=8, spp=32, max_depth=depth, seed=3
        ).histogram[0, 0]
    opl = bins.centres_opl_m()
    # direct returns: the corner edge is the farthest visible point (z = 1.5 m -> OPL 3.0 m)
    late = opl > 3.0 + 2 * bins.width_opl_m
    assert h[2].sum() > 0
    assert h[2][late].sum() == 0.0
    assert h[3][late].sum() > 0.02 * h[3].sum()
    # the extra bounce only adds energy; paths via the corner's edge are barely longer than direct
    assert h[3].sum() > h[2].sum()


def test_two_surfaces_in_one_zone_give_two_peaks(mi):
    """Half the zone on a near plane, half on a far one: two peaks at 2 d1 and 2 d2 with energies in
    the ratio of their rho / d^2 (equal areas)."""
    from sensors.mitsuba import geometry, transient

    fp = geometry.planar_grid_footprints(1, 1, 10, 10)
    pat = geometry.flash_pattern(10, 10, 1.0)
    near = _plane(mi, 1.0, 0.5, size=2.0, offset_x=-1.0)  # covers x < 0
    far = _plane(mi, 2.0, 0.5, size=4.0)
    bins = transient.TimeBins(300, 50e-12, 0.0)
    scene = _scene(mi, [near, far], pat, np.eye(4), radius=5e-4)
    h = transient.render_transient(scene, fp, np.eye(4), bins, sub=16, spp=4, max_depth=2).histogram[0, 0]
    opl = bins.centres_opl_m()
    e_near = h[np.abs(opl - 2.0) < 0.1].sum()
    e_far = h[np.abs(opl - 4.0) < 0.1].sum()
    assert e_near + e_far == pytest.approx(h.sum(), rel=1e-6)
    assert e_near / e_far == pytest.approx(4.0, rel=0.05)
    assert opl[np.argmax(h * (opl < 3))] == pytest.approx(2.0, abs=bins.width_opl_m)
    assert opl[np.argmax(h * (opl > 3))] == pytest.approx(4.0, abs=bins.width_opl_m)


def test_mirror_returns_through_finite_aperture(mi):
    """A 45-degree mirror 1 m ahead shows a diffuse wall 1.5 m to the side. The light path laser ->
    mirror -> wall -> mirror -> receiver has two specular vertices: the path tracer closes it only
    by hitting the laser's finite aperture (a point light would give exactly zero). Its energy
    matches ray mode's folded specular bounce (within Monte Carlo noise), at OPL 2 (1 + 1.5) m."""
    from sensors.mitsuba import raycast, transient

    fp, pat = _dot(1.0)
    mirror = {
        "type": "rectangle",
        "bsdf": {"type": "conductor"},
        "to_world": mi.ScalarTransform4f().translate([0, 0, 1.0]).rotate([0, 1, 0], 135).scale(0.5),
    }
    wall = {
        "type": "rectangle",
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}},
        "to_world": mi.ScalarTransform4f().translate([1.5, 0, 1.0]).rotate([0, 1, 0], -90).scale(3.0),
    }
    rr = raycast.ray_returns(_scene(mi, [mirror, wall]), fp, np.eye(4), np.eye(4), pat, sub=4, spp=1)
    assert np.all(rr.energy > 0)
    np.testing.assert_allclose(rr.opl_m, 5.0, rtol=2e-3)
    bins = transient.TimeBins(200, 100e-12, 0.0)
    opl = bins.centres_opl_m()
    scene = _scene(mi, [mirror, wall], pat, np.eye(4), radius=0.05)
    e = {}
    for depth in (3, 4):
        h = transient.render_transient(scene, fp, np.eye(4), bins, sub=4, spp=16384, max_depth=depth, seed=1)
        e[depth] = h.histogram[0, 0][np.abs(opl - 5.0) < 0.1].sum()
    assert e[3] == 0.0  # four vertices (mirror, wall, mirror, laser) are needed
    # hitting a 5 cm aperture by BSDF sampling is rare: heavy-tailed noise (seeds 0-5 gave 0.85-1.26)
    assert e[4] == pytest.approx(rr.energy.sum(), rel=0.35)


def test_ambient_radiance_of_a_plane_under_uniform_sky(mi):
    """A diffuse plane of reflectance rho under a uniform environment of radiance L reflects rho L
    (irradiance pi L, Lambertian radiance rho E / pi): what the ambient probe must see."""
    from sensors.mitsuba import geometry, raycast

    fp = geometry.planar_grid_footprints(2, 2, 20, 20)
    scene = mi.load_dict(
        {
            "type": "scene",
            "p": _plane(mi, 1.0, 0.4, size=200.0),
            "sky": {"type": "constant", "radiance": {"type": "rgb", "value": 0.25}},
        }
    )
    L = raycast.footprint_radiance(scene, fp, np.eye(4), sub=4, spp=64, max_depth=2)
    np.testing.assert_allclose(L, 0.4 * 0.25, rtol=0.03)


def test_bad_inputs_are_rejected_with_the_field_named(mi):
    from sensors.mitsuba import backend, geometry, transient

    with pytest.raises(ValueError, match="llvm_ad_mono"):
        backend.resolve_variant("llvm_ad_spectral_nope")
    with pytest.raises(ValueError, match="scalar"):
        backend.resolve_variant("scalar_mono")

    with pytest.raises(ValueError, match="count"):
        transient.TimeBins(0, 1e-10)
    with pytest.raises(ValueError, match="width_s"):
        transient.TimeBins(10, -1e-10)
    with pytest.raises(ValueError, match="half_u"):
        fp = geometry.planar_grid_footprints(2, 2, 10, 10)
        geometry.Footprints(
            fp.anchor, fp.axis_u, fp.axis_v, -fp.half_u, fp.half_v, fp.aperture_normal, fp.grid_shape, fp.kind
        )
    with pytest.raises(ValueError, match="fov"):
        geometry.planar_grid_footprints(2, 2, 0.0, 10)
    fp, pat = _dot()
    scene = _scene(mi, [_plane(mi, 1.0, 0.5)], pat, np.eye(4))
    with pytest.raises(ValueError, match="max_depth"):
        transient.render_transient(scene, fp, np.eye(4), transient.TimeBins(10, 1e-10), max_depth=1)


def test_mirror_facing_the_sensor_shows_it_its_laser(mi):
    """A mirror square to the view returns the laser aperture's own light at OPL 2 d: transient
    (the disk is in the scene) and ray mode (analytic aperture test) agree on that return."""
    from sensors.mitsuba import raycast, transient

    fp, pat = _dot(0.5)
    mirror = {
        "type": "rectangle",
        "bsdf": {"type": "conductor"},
        "to_world": mi.ScalarTransform4f().translate([0, 0, 1.0]).rotate([1, 0, 0], 180).scale(1.0),
    }
    radius = 0.02  # larger than the footprint's spread back at the sensor (2 m * tan 0.5 deg = 1.7 cm)
    wl = np.eye(4)
    rr = raycast.ray_returns(
        _scene(mi, [mirror]), fp, np.eye(4), wl, pat, sub=4, spp=1, laser_radius_m=radius
    )
    bins = transient.TimeBins(100, 100e-12, 0.0)
    h = transient.render_transient(
        _scene(mi, [mirror], pat, wl, radius=radius), fp, np.eye(4), bins, sub=4, spp=4, max_depth=3
    ).histogram[0, 0]
    opl = bins.centres_opl_m()
    assert opl[np.argmax(h)] == pytest.approx(2.0, abs=bins.width_opl_m)
    np.testing.assert_allclose(rr.opl_m, 2.0, rtol=1e-3)
    assert h.sum() == pytest.approx(rr.energy.sum(), rel=0.05)


def test_variant_switch_keeps_plugins_working(mi):
    """use_variant re-registers mitransient's and the laser's plugins for the new variant: the same
    grey scene gives the same returns in llvm_ad_rgb and back in llvm_ad_mono."""
    from sensors.mitsuba import backend, shapes
    from sensors.mitsuba.returns import render_returns
    from sensors.mitsuba.settings import RenderSettings
    from sensors.preset import get_preset

    settings = RenderSettings(mode="transient", subpixels=4, spp=4, max_depth=2, seed=3)
    preset = get_preset("vl53l5cx_4x4")
    energy = {}
    try:
        for variant in ("llvm_ad_rgb", "llvm_ad_mono"):
            assert backend.use_variant(variant) == variant
            r = render_returns([shapes.plane(1.5, 0.5)], preset, np.eye(4), settings)
            energy[variant] = r.transient.sum()
    finally:
        backend.use_variant("llvm_ad_mono")
    assert energy["llvm_ad_rgb"] == pytest.approx(energy["llvm_ad_mono"], rel=1e-4)
    assert backend.active_variant() == "llvm_ad_mono"


def test_chunked_transient_equals_single_pass(mi, monkeypatch):
    """Sensors whose film does not fit in one pass are rendered in footprint chunks: same result."""
    from sensors.mitsuba import geometry, transient

    fp = geometry.planar_grid_footprints(3, 4, 40, 30)
    pat = geometry.flash_pattern(40, 30, 1.1)
    scene = _scene(mi, [_plane(mi, 1.5, 0.5, tilt_deg=20)], pat, np.eye(4))
    bins = transient.TimeBins(128, 100e-12)
    one = transient.render_transient(scene, fp, np.eye(4), bins, sub=8, spp=4, max_depth=2)
    monkeypatch.setattr(transient, "FILM_FLOATS_LIMIT", 8 * 8 * 128 * 4 * 5)  # 5 footprints per pass
    chunked = transient.render_transient(scene, fp, np.eye(4), bins, sub=8, spp=4, max_depth=2)
    np.testing.assert_allclose(chunked.histogram.sum(-1), one.histogram.sum(-1), rtol=0.03)
    np.testing.assert_allclose(chunked.steady, one.steady, rtol=0.03)
    opl = bins.centres_opl_m()

    def mean_opl(h):
        return (h * opl).sum(-1) / h.sum(-1)

    np.testing.assert_allclose(
        mean_opl(chunked.histogram), mean_opl(one.histogram), atol=bins.width_opl_m / 4
    )


def test_spinning_beams_transient_matches_ray_mode(mi):
    """Spinning-LiDAR beams (Velodyne frame, co-located receiver inside the spherical laser
    aperture) on a wall 2 m ahead: transient and ray returns agree (total within 3%, each beam
    within 12%) when the aperture is small against the beam's footprint."""
    from sensors.mitsuba import geometry, laser, raycast, transient

    wall = {
        "type": "rectangle",
        "to_world": mi.ScalarTransform4f().translate([2, 0, 0]).rotate([0, 1, 0], -90).scale(5),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}},
    }
    fp, pat = geometry.spinning_footprints(
        [-5.0, 0.0, 5.0], 2.0, 0.5, azimuth_start_deg=-4.0, azimuth_count=5
    )
    rr = raycast.ray_returns(
        _scene(mi, [wall]), fp, np.eye(4), np.eye(4), pat, sub=8, spp=1, specular_bounce=False
    )
    e_ray = np.bincount(rr.footprint, weights=rr.energy, minlength=fp.count)
    assert np.all(e_ray > 0)
    scene = mi.load_dict({"type": "scene", "w": wall, "l": laser.laser_aperture(np.eye(4), pat, 2e-4)})
    assert laser.receiver_inside_aperture(np.eye(4), np.eye(4), pat, 2e-4)
    bins = transient.TimeBins(400, 50e-12)
    h = transient.render_transient(
        scene, fp, np.eye(4), bins, sub=8, spp=64, max_depth=2, pass_through_vertices=1
    )
    e_t = h.histogram.reshape(fp.count, -1).sum(-1)
    assert e_t.sum() == pytest.approx(e_ray.sum(), rel=0.03)
    np.testing.assert_allclose(e_t, e_ray, rtol=0.12)


def _small_pose(x_m: float, y_m: float, z_m: float, angle_deg: float) -> np.ndarray:
    """A pose turned by ``angle_deg`` about a skew axis: no entry of it is 0, 1 or equal to another."""
    axis = np.array([0.3, 0.8, 0.52]) / np.linalg.norm([0.3, 0.8, 0.52])
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    a = np.radians(angle_deg)
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)
    pose[:3, 3] = [x_m, y_m, z_m]
    return pose


def test_a_moved_sensor_reuses_the_compiled_kernels(mi):
    """The sensor's pose enters the kernels as inputs, not as literals of their code: the same
    scene seen from another pose (a trajectory, a replayed frame with an edited camera) finds every
    kernel in Dr.Jit's cache instead of compiling it again (``dtof simulate`` of a 640x480 street
    frame moved by 5 cm: 2.3 -> 0.56 s, kernel compilation 1.5 -> 0.02 s)."""
    import drjit as dr

    from sensors.mitsuba import transient

    fp, pat = _dot(0.25)
    bins = transient.TimeBins(100, 200e-12, 0.0)  # 6 m of path: the return is at 4 m
    scene = _scene(mi, [_plane(mi, 2.0, 0.5, size=8.0)], pat, np.eye(4), radius=5e-4)
    # two general poses, inside the laser's spot (Dr.Jit merges equal scalars, so a pose with
    # repeated entries, the identity's zeros and ones, packs its inputs differently)
    pose, moved = (_small_pose(0.004, -0.003, 0.011, 0.21), _small_pose(-0.002, 0.005, 0.007, -0.33))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # drop what came before
        first = transient.render_transient(scene, fp, pose, bins, sub=2, spp=4, max_depth=2, seed=3)
        dr.kernel_history()
        second = transient.render_transient(scene, fp, moved, bins, sub=2, spp=4, max_depth=2, seed=3)
        launched = [k for k in dr.kernel_history() if k.get("type") == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert launched, "no kernel ran: the check would say nothing"
    assert all(k["cache_hit"] for k in launched), [k["hash"] for k in launched if not k["cache_hit"]]
    assert first.histogram.sum() > 0 and second.histogram.sum() > 0
