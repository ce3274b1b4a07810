"""``trainer.evaluate.PeakMemory`` on CPU counts memory that malloc reuses (issue 32: the report
printed 0.0 MB for nearly every method, because the resident set does not grow when an allocation
is served from pages earlier calls freed)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from trainer.evaluate import PeakMemory, _heap_meter

pytestmark = pytest.mark.trainer

MB = 2**20


def test_an_allocation_served_from_freed_memory_still_counts():
    for _ in range(3):  # glibc raises its mmap threshold after such frees: the next one reuses the heap
        a = np.ones(20 * MB // 8)
        del a
    with PeakMemory("cpu") as mem:
        b = np.ones(20 * MB // 8)
        b += 1.0
        # the meter samples from a thread, which runs when the interpreter lets it (every 5 ms at
        # the most, sys.getswitchinterval()): on a fast CPU the two lines above finish sooner
        time.sleep(0.05)
        del b
    assert 19 * MB <= mem.peak_bytes <= 40 * MB, mem.peak_bytes / MB


def test_nothing_allocated_reads_about_zero():
    with PeakMemory("cpu") as mem:
        sum(range(1000))
    assert mem.peak_bytes < 2 * MB


def test_the_heap_meter_exists_on_this_glibc_machine():
    # CI and the dev machines run glibc (Debian): the RSS fallback is for other C libraries only.
    assert _heap_meter() is not None
