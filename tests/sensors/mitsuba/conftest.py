"""Fixtures of the Mitsuba sensor tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def mi():
    """The ``mitsuba`` module on the LLVM mono variant the simulator uses on a CPU."""
    from sensors.mitsuba import backend

    backend.use_variant("llvm_ad_mono")
    import mitsuba

    return mitsuba
