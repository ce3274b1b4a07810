"""``dtof simulate``'s help lists every built-in preset (it named 7 of 11), and its summary says how
many zones got a valid reading (status 5 or 9)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

pytestmark = pytest.mark.core


def test_simulate_help_lists_every_preset(capsys):
    from dtof.cli import main
    from sensors.preset import list_presets

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    missing = [name for name in list_presets() if name not in text]
    assert not missing, f"dtof simulate --help leaves out {missing}"


def test_valid_zones_are_counted_over_the_written_frames(tmp_path, capsys):
    from dtof.simulate import _print_zones
    from sensors.estimate import STATUS_MERGED, STATUS_NO_TARGET, STATUS_VALID, valid_zone_count

    status = np.full((4, 4, 2), STATUS_NO_TARGET, np.uint8)
    status[0, 0, 0] = STATUS_VALID
    status[1, 1, 1] = STATUS_MERGED  # a second target counts too
    status[2, 2, 0] = 8  # signal too low: not a valid reading
    assert valid_zone_count(status) == (2, 16)
    paths = []
    for i in range(2):
        p = tmp_path / f"{i}.npz"
        np.savez(p, target_status=status, depth=np.zeros((3, 4), np.float32))
        paths.append(p)
    _print_zones(argparse.Namespace(sensor="vl53l5cx_4x4"), paths)
    assert (
        "4 of 32 zones (12.5 %) got a valid reading (status 5 or 9) in 2 frame(s)" in capsys.readouterr().out
    )


def test_one_preset_file_given_as_a_path_is_one_preset(tmp_path):
    """``simulate_dataset`` takes one preset or a list; a ``Path`` to a preset file is one preset
    (read, and refused by its name when missing), not a sequence of anything."""
    from pathlib import Path

    from sensors.simulate import simulate_dataset

    with pytest.raises(Exception, match="nosuch.toml") as info:
        simulate_dataset(tmp_path, Path(tmp_path / "nosuch.toml"))
    assert not isinstance(info.value, TypeError)
