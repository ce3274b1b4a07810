"""Noise augmentations and inpainting masks of the image-space simulator."""

from __future__ import annotations

import numpy as np
import pytest
from imagespace_scenes import box_scene, room_scene, unique_scene
from scipy import stats

from sensors.imagespace import (
    EdgeHoles,
    GaussianNoise,
    Outliers,
    PerlinHoles,
    RandomPoints,
    SpatialJitter,
    SquareHoles,
    chain,
    depth_edges,
    edge_mask,
    jitter_points,
    perlin_mask,
    square_mask,
)

pytestmark = pytest.mark.core


def test_gaussian_noise_is_proportional_to_depth():
    z, K = room_scene(240, 320)
    sigma = 0.01
    out = GaussianNoise((sigma, sigma))(z, K, np.random.default_rng(0))
    valid = z > 0
    rel = out[valid] / z[valid] - 1.0
    n = rel.size
    assert abs(rel.mean()) < 5 * sigma / np.sqrt(n)
    assert abs(rel.std() / sigma - 1.0) < 5 / np.sqrt(2 * n)
    # proportional: the absolute error grows with depth (near vs far halves)
    err = np.abs(out[valid] - z[valid])
    near = z[valid] < np.median(z[valid])
    ratio = err[~near].mean() / err[near].mean()
    expected = z[valid][~near].mean() / z[valid][near].mean()
    assert abs(ratio / expected - 1.0) < 0.05
    assert stats.normaltest(rel).pvalue > 1e-4


def test_gaussian_noise_sigma_drawn_in_range():
    z, K = room_scene(60, 80)
    valid = z > 0
    sigmas = []
    for s in range(50):
        out = GaussianNoise((0.0, 0.02))(z, K, np.random.default_rng(s))
        sigmas.append(np.std(out[valid] / z[valid] - 1.0))
    assert max(sigmas) < 0.02 * 1.1 and min(sigmas) < 0.004 and max(sigmas) > 0.015


def test_outliers_fraction_range_and_uniformity():
    z, K = room_scene(240, 320)
    near, far = float(z[z > 0].min()), float(z[z > 0].max())
    base = RandomPoints(5000, 5000)
    step = Outliers((0.002, 0.01))
    fractions, values = [], []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        sparse = base(z, K, rng)
        from sensors.imagespace import GroundTruth

        gt = GroundTruth.from_depth(z, K)
        out = step.apply(sparse.copy(), gt, rng)
        changed = out != sparse
        assert np.count_nonzero(out) == 5000  # outliers replace measurements, none added
        fractions.append(changed.sum() / 5000)
        values.append(out[changed])
    fractions = np.array(fractions)
    assert fractions.min() >= 0.002 - 1e-3 and fractions.max() <= 0.01 + 1e-3
    assert fractions.max() - fractions.min() > 0.004
    values = np.concatenate(values)
    assert values.min() >= near and values.max() <= far
    assert stats.kstest(values, stats.uniform(loc=near, scale=far - near).cdf).pvalue > 1e-3


def test_outlier_count_is_exact_for_a_fixed_fraction():
    z, K = room_scene(120, 160)
    sparse = RandomPoints(2000, 2000)(z, K, np.random.default_rng(0))
    out = chain(RandomPoints(2000, 2000), Outliers((0.005, 0.005)))(z, K, np.random.default_rng(0))
    # same stream: the first step reproduces ``sparse``; exactly round(0.005 * 2000) = 10 changed
    assert int((out != sparse).sum()) == 10


@pytest.mark.parametrize("radius", [1.0, 2.5, 6.0])
def test_jitter_bound_and_point_count(radius):
    z, K = unique_scene(120, 160)
    h, w = z.shape
    moved_max = 0.0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        sparse = RandomPoints(300, 300)(z, K, rng)
        out = jitter_points(sparse, radius, rng)
        assert np.count_nonzero(out) == 300
        v, u = np.nonzero(out)
        src = np.rint((out[v, u].astype(np.float64) - 1.0) / 1e-4).astype(int)  # unique depth -> source pixel
        sv, su = np.divmod(src, w)
        d = np.hypot(v - sv, u - su)
        assert d.max() <= radius + 1e-9
        moved_max = max(moved_max, d.max())
        assert set(zip(sv, su, strict=True)) <= set(zip(*np.nonzero(sparse), strict=True))
    assert moved_max >= np.floor(radius) - 1e-9  # the whole disk is used


def test_jitter_offsets_uniform_over_the_disk():
    z, K = unique_scene(200, 200)
    rng = np.random.default_rng(3)
    sparse = RandomPoints(4000, 4000)(z, K, rng)
    out = jitter_points(sparse, 2.0, rng)
    v, u = np.nonzero(out)
    src = np.rint((out[v, u].astype(np.float64) - 1.0) / 1e-4).astype(int)
    sv, su = np.divmod(src, 200)
    offsets = list(zip(v - sv, u - su, strict=True))
    disk = [(a, b) for a in range(-2, 3) for b in range(-2, 3) if a * a + b * b <= 4]
    counts = np.array([offsets.count(o) for o in disk])
    assert counts.sum() == len(offsets)
    assert stats.chisquare(counts).pvalue > 1e-3


def test_dense_jitter_is_a_bounded_coherent_warp():
    z, K, _ = box_scene(120, 160)
    out = SpatialJitter((0.02, 0.02))(z, K, np.random.default_rng(0))
    assert (out > 0).mean() > 0.9  # dense maps stay dense
    assert set(np.unique(out[out > 0])) <= {1.0, 4.0}
    r = 0.02 * np.hypot(120, 160)
    changed = out != z
    assert changed.any()
    # every changed pixel took its value from a pixel within the bound
    v, u = np.nonzero(changed)
    for vi, ui in zip(v[::7], u[::7], strict=True):
        r0, r1 = max(0, vi - int(r) - 1), vi + int(r) + 2
        c0, c1 = max(0, ui - int(r) - 1), ui + int(r) + 2
        assert (z[r0:r1, c0:c1] == out[vi, ui]).any() or out[vi, ui] == 0


@pytest.mark.parametrize("coverage", [0.05, 0.15, 0.2, 0.25, 0.5])
def test_square_and_perlin_mask_coverage(coverage):
    for seed in range(10):
        sq = square_mask((120, 160), coverage, np.random.default_rng(seed))
        assert abs(sq.mean() - coverage) <= 0.002
        pm = perlin_mask((240, 320), coverage, np.random.default_rng(seed))
        assert abs(pm.mean() - coverage) <= 0.005


def test_square_mask_is_made_of_squares():
    # a coverage of exactly one 12 px square with 12 px sides: the mask is that square
    for seed in range(5):
        m = square_mask((120, 160), 144 / (120 * 160), np.random.default_rng(seed), side_frac=(0.1, 0.1))
        rows, cols = np.nonzero(m)
        assert m.sum() == 144
        assert rows.max() - rows.min() == 11 and cols.max() - cols.min() == 11


def test_perlin_mask_is_irregular_not_noise():
    m = perlin_mask((240, 320), 0.2, np.random.default_rng(1))
    # blobs: few boundary pixels relative to the area (white noise would have ~4x area)
    boundary = (m[1:, :] != m[:-1, :]).sum() + (m[:, 1:] != m[:, :-1]).sum()
    assert boundary < 0.5 * m.sum()


def test_edge_mask_is_aligned_with_depth_edges():
    z, K, _ = box_scene(120, 160)
    edges = depth_edges(z)
    assert edges.any()
    for seed in range(5):
        m = edge_mask(edges, 6.0, np.random.default_rng(seed))
        assert m.any()
        ys, xs = np.nonzero(m)
        ey, ex = np.nonzero(edges)
        d = np.sqrt(((ys[:, None] - ey[None, :]) ** 2 + (xs[:, None] - ex[None, :]) ** 2).min(axis=1))
        assert d.max() <= 6.0 + 1e-6
        assert m.sum() < (np.hypot(*np.mgrid[-6:7, -6:7]) <= 6).sum() * edges.sum()  # not the full band


@pytest.mark.parametrize("step", [SquareHoles(), PerlinHoles(), EdgeHoles()])
def test_hole_steps_only_remove(step):
    z, K = room_scene(120, 160)
    out = step(z, K, np.random.default_rng(2))
    kept = out > 0
    np.testing.assert_array_equal(out[kept], z[kept])
    assert kept.sum() < (z > 0).sum()


def test_noise_preset_on_a_simulated_sensor_map_only_degrades_its_measurements():
    from sensors.imagespace import get_pipeline

    # an 8x8-zone sensor projected into a 96x128 camera: one measurement per zone centre
    z, K = room_scene(96, 128)
    sensor = np.zeros_like(z)
    rows, cols = np.meshgrid(np.arange(6, 96, 12), np.arange(8, 128, 16), indexing="ij")
    sensor[rows, cols] = z[rows, cols]
    n0 = int((sensor > 0).sum())
    near, far = sensor[sensor > 0].min(), sensor[sensor > 0].max()
    pipe = get_pipeline("noise")
    changed = 0
    for seed in range(40):
        out = pipe(sensor, K, np.random.default_rng(seed))
        assert int((out > 0).sum()) <= n0
        vals = out[out > 0]
        # Gaussian noise (sigma <= 2%, 5 sigma) or an outlier within the sensor map's planes
        assert vals.size == 0 or (vals.min() >= near * 0.9 and vals.max() <= far * 1.1)
        changed += int(not np.array_equal(out, sensor))
    assert changed > 20


def _ranged_classes():
    """Every image-space step (and config) with drawn-range fields, with those fields' bounds."""
    import dataclasses
    import importlib

    found = {}
    for mod in ("masks", "noise", "rotating", "subvga"):
        module = importlib.import_module(f"sensors.imagespace.{mod}")
        for obj in vars(module).values():
            if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == module.__name__:
                fields = dataclasses.fields(obj)
                ranged = {f.name: f.metadata["bounds"] for f in fields if "bounds" in f.metadata}
                if ranged:
                    found[obj.__name__] = (obj, ranged)
    return found


RANGED = _ranged_classes()


def test_the_steps_declare_their_drawn_ranges():
    assert {"SquareHoles", "PerlinHoles", "EdgeHoles", "GaussianNoise", "SpatialJitter"} <= set(RANGED)
    assert {"Outliers"} <= set(RANGED)
    assert {"SubVGA", "RotatingConfig"} <= set(RANGED)


@pytest.mark.parametrize("name", sorted(RANGED))
def test_a_drawn_range_outside_its_bounds_or_reversed_is_refused_by_name(name):
    from frameio.errors import ConfigError

    cls, ranged = RANGED[name]
    cls()  # the defaults are inside their bounds
    for field, (lo, hi) in ranged.items():
        bad = [(1.0, 0.5)]  # reversed
        if lo is not None:
            bad.append((lo - 1.0, lo))
        if hi is not None:
            bad.append((hi, hi + 1.0))
        for value in bad:
            with pytest.raises(ConfigError, match=rf"^{name}\.{field} must be"):
                cls(**{field: value})
