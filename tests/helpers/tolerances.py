"""The tolerances of comparisons between renders, trainings or stored references (docs/testing.md).

A renderer, a BLAS or torch gives the same bits only in the same process with the same thread
count: another CPU model picks other SIMD kernels, another thread split adds in another order.
So outputs compared with a stored file, or across processes or runs, are compared to these
tolerances; an assert that stays exact says at the assert why the equality is by construction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CODE_VALUES = 1
"""8- or 16-bit images (rgb.png, a 16-bit LUT): at most one code value apart. The last step of
quantisation is where a float differing in its last bit shows; a wrong image is many codes off."""
GEOMETRY_RTOL = 1e-6
"""Float32 geometry maps (z_depth, ray_distance, metres): a dozen ulps of float32 (6e-8), which a
different thread split or SIMD path stays within and a different frame (seed, camera) does not."""
GEOMETRY_ATOL_M = 1e-6
"""With :data:`GEOMETRY_RTOL`: for values near 0 (0 is "no hit"; a hit is > clip_start)."""
UNIT_ATOL = 1e-5
"""Float32 maps in 0..1 (normals, albedo, NIR reflectance): Cycles' multi-threaded normals differ
by a float32 rounding in a few pixels between runs (measured < 1e-6)."""
PHOTO_RTOL = 1e-5
"""What the photo pipeline measured on a render of the same frame in another process (metered
luminance, and with :data:`EXPOSURE_ATOL_EV` the exposure it chose): Cycles' float render differs
in its last bits between processes (measured: 3.6e-10 to 1.7e-7 relative in the metered mean),
while one code value of rgb.png is 4e-3 of full scale."""
EXPOSURE_ATOL_EV = 1e-5
"""Exposures are logarithms, so near 0 EV a relative tolerance means nothing: 1e-5 EV is a gain
7e-6 apart (measured between processes: 2.4e-7 EV)."""
LOSS_RTOL = 1e-5
"""Training losses and weights of two runs of the same steps (torch's CPU kernels)."""


def assert_codes_close(actual, expected, what: str, max_codes: int = CODE_VALUES) -> int:
    """Integer images at most ``max_codes`` code values apart; returns how many entries differ at
    all. The failure message names ``what`` and counts the differing entries."""
    a, b = np.asarray(actual), np.asarray(expected)
    assert a.shape == b.shape, f"{what}: shape {a.shape}, expected {b.shape}"
    diff = np.abs(a.astype(np.int64) - b.astype(np.int64))
    differing = int(np.count_nonzero(diff))
    worst = int(diff.max()) if diff.size else 0
    assert worst <= max_codes, (
        f"{what}: {differing} of {diff.size} entries differ, by up to {worst} code values "
        f"(allowed: {max_codes}; {int(np.count_nonzero(diff > max_codes))} beyond it)"
    )
    return differing


def assert_maps_close(
    actual, expected, what: str, rtol: float = GEOMETRY_RTOL, atol: float = GEOMETRY_ATOL_M
) -> None:
    """Float maps equal to ``rtol``/``atol`` (numpy's message counts the mismatched entries)."""
    a, b = np.asarray(actual), np.asarray(expected)
    assert a.shape == b.shape, f"{what}: shape {a.shape}, expected {b.shape}"
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol, err_msg=what)


def read_ply(path) -> tuple[str, np.ndarray, np.ndarray]:
    """(header, vertex rows (N, P) float32, triangles (M, 3) int32) of a binary PLY as
    ``studio.mitsuba.export.write_ply`` writes it (float vertex properties, uchar-int face lists of
    triangles); independent of the writer's code, so a test reading it checks the file itself."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii")
    lines = header.splitlines()
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in lines if ln.startswith("element ")}
    props = sum(1 for ln in lines if ln.startswith("property float "))
    n_bytes = counts["vertex"] * props * 4
    vertices = np.frombuffer(data[end : end + n_bytes], dtype="<f4").reshape(-1, props)
    faces = np.frombuffer(data[end + n_bytes :], dtype=[("n", "u1"), ("v", "<i4", (3,))])
    assert len(faces) == counts["face"] and (faces["n"] == 3).all(), f"{path}: not a triangle list"
    return header, vertices, faces["v"]


def assert_meshes_match(actual_dir, expected_dir, what: str) -> int:
    """The PLY files of two exported scene folders (``scene/meshes``) describe the same meshes:
    the same files, headers and triangles (integers, exact: the order of the triangles is the
    geometry's, not the run's), vertex rows within :data:`GEOMETRY_ATOL_M` (positions in metres;
    normals and UVs, being 0..1-sized, far inside it). Returns the number of files compared."""
    a_files = sorted(p.name for p in Path(actual_dir).glob("*.ply"))
    b_files = sorted(p.name for p in Path(expected_dir).glob("*.ply"))
    assert a_files == b_files, f"{what}: other mesh files ({len(a_files)} vs {len(b_files)})"
    for name in a_files:
        ha, va, fa = read_ply(Path(actual_dir) / name)
        hb, vb, fb = read_ply(Path(expected_dir) / name)
        assert ha == hb, f"{what}/{name}: other header"
        assert np.array_equal(fa, fb), (
            f"{what}/{name}: {int((fa != fb).any(axis=1).sum())} of {len(fa)} triangles differ"
        )
        np.testing.assert_allclose(va, vb, rtol=0.0, atol=GEOMETRY_ATOL_M, err_msg=f"{what}/{name}")
    return len(a_files)
