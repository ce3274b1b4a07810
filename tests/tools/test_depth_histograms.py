"""tools/depth_histograms.py: pooled depth statistics of hand-made frames, and the real RGB-D samples
read through their importer agree with the published encodings decoded by hand."""

from __future__ import annotations

import sys

import cv2
import numpy as np
import pytest
from studio_runs import ROOT

from frameio import write_exr

sys.path.insert(0, str(ROOT / "tools"))

import depth_histograms as dh  # noqa: E402

SAMPLES = next(
    (p / "real-samples" for p in (ROOT / "shared", ROOT.parent / "shared") if (p / "real-samples").is_dir()),
    ROOT.parent / "shared" / "real-samples",
)


@pytest.mark.core
def test_pooled_statistics_weigh_pixels_and_ignore_invalid_ones():
    a = np.full((4, 5), 2.0)
    a[0, :] = 0.0  # no surface
    b = np.full((2, 5), 8.0)
    b[0, 0] = np.inf
    r = dh.summarise([a, b])
    assert r["frames"] == 2
    assert r["valid_share"] == pytest.approx((15 + 9) / 30, abs=1e-4)
    assert r["percentiles_m"]["5"] == pytest.approx(2.0) and r["percentiles_m"]["95"] == pytest.approx(8.0)
    assert r["percentiles_m"]["50"] == pytest.approx(2.0)  # 15 of 24 valid pixels are at 2 m
    hist = np.array(r["histogram"])
    assert hist.sum() == pytest.approx(1.0)
    at = lambda z: int(np.searchsorted(dh.BINS_M, z, side="right")) - 1  # noqa: E731
    assert hist[at(2.0)] == pytest.approx(15 / 24, abs=1e-5) and hist[at(8.0)] == pytest.approx(
        9 / 24, abs=1e-5
    )
    with pytest.raises(ValueError, match="no valid depth"):
        dh.summarise([np.zeros((3, 3))])


@pytest.mark.core
def test_command_on_rendered_frames_writes_the_plot_and_names_an_empty_dataset(tmp_path, capsys):
    for i, z in enumerate((1.0, 3.0)):
        folder = tmp_path / "room" / f"{i:06d}"
        folder.mkdir(parents=True)
        write_exr(folder / "z_depth.exr", np.full((6, 8), z, np.float32))
    plot = tmp_path / "fig" / "depth.png"
    assert dh.main([str(tmp_path / "room"), "--plot", str(plot), "--json", str(tmp_path / "d.json")]) == 0
    assert "room: 2 frames, valid 1.00" in capsys.readouterr().out
    assert cv2.imread(str(plot)) is not None
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="empty: no depth maps found"):
        dh.main([str(tmp_path / "empty")])


@pytest.mark.core
@pytest.mark.skipif(not SAMPLES.is_dir(), reason=f"{SAMPLES} not present")
def test_real_samples_match_their_published_encodings():
    groups = dh.real_depths(SAMPLES / "rgbd-open3d")
    redwood = groups["Redwood (PrimeSense)"]
    assert len(redwood) == 5
    # Redwood: uint16 PNG in millimetres (the folder's README), decoded here by hand
    raw = cv2.imread(str(SAMPLES / "rgbd-open3d" / "depth" / "00000.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_allclose(redwood[0], raw / 1000.0, rtol=1e-6)
    kinect = groups["NYU + SUN RGB-D + TUM (Kinect v1 and others)"]
    assert len(kinect) == 3
    for z in kinect:  # room-scale indoor captures: most valid depth between 0.5 and 10 m
        v = z[z > 0]
        assert 0.5 < np.median(v) < 10.0 and (v < 10.0).mean() > 0.95
    (name, arkit), *_ = dh.arkit_depths(SAMPLES / "arkit")
    r = dh.summarise([arkit])
    assert 1.5 <= r["percentiles_m"]["5"] and r["percentiles_m"]["95"] <= 3.5  # the README: about 1.5-3.5 m
