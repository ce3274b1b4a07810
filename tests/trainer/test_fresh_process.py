"""Library calls in a fresh interpreter (``trainer.fresh_process``): the result comes back, the
exception is raised here (a user error and an interrupt with their types), nothing of this process's
modules is there."""

from __future__ import annotations

import sys

import pytest

from frameio.errors import ConfigError
from frameio.stop import Stopped
from trainer.fresh_process import call_in_fresh_process

pytestmark = pytest.mark.core


def _modules_and_pid(name: str):
    import os
    import sys

    return name in sys.modules, os.getpid()


def _raise(exc: BaseException):
    raise exc


def test_result_comes_back_from_another_process():
    import os
    import sys

    import numpy  # noqa: F401  (in this process, not in the child)

    assert "numpy" in sys.modules
    loaded, pid = call_in_fresh_process(_modules_and_pid, "numpy")
    assert not loaded and pid != os.getpid()


def test_exceptions_are_raised_here_with_their_types():
    with pytest.raises(ConfigError, match="--count 0"):
        call_in_fresh_process(_raise, ConfigError("--count 0: must be >= 1"))
    with pytest.raises(Stopped) as info:
        call_in_fresh_process(_raise, Stopped(15))
    assert info.value.signum == 15


def _sys_path():
    import sys

    return list(sys.path)


def test_the_child_does_not_inherit_the_folders_import_bpy_added(monkeypatch, tmp_path):
    """``import bpy`` puts ``bpy/<version>/scripts/modules`` on sys.path; a child that inherited it
    would find Blender's inner bpy package first and fail (``No module named '_bpy'``)."""
    from trainer.fresh_process import child_sys_path

    added = [
        str(tmp_path / "site-packages" / "bpy" / "5.0" / "scripts" / sub) for sub in ("modules", "startup")
    ]
    kept = [str(tmp_path / "site-packages"), str(tmp_path / "my_bpy_scripts"), str(tmp_path / "bpy" / "docs")]
    assert child_sys_path(added + kept) == kept
    monkeypatch.setattr(sys, "path", [*added, *sys.path])
    child = call_in_fresh_process(_sys_path)
    assert not set(added) & set(child)
