"""The one graceful stop (``frameio.stop``) and the one error path of a command
(``frameio.command.run_guarded``): signals sent to this process, handlers put back."""

from __future__ import annotations

import os
import pickle
import signal
import threading
import time

import pytest

from frameio.command import run_guarded
from frameio.errors import ConfigError
from frameio.stop import GracefulStop, Stopped

pytestmark = pytest.mark.core


@pytest.fixture(autouse=True)
def python_default_handlers():
    """Each test starts from Python's own handlers (SIGINT: default_int_handler, SIGTERM: SIG_DFL),
    whatever an earlier test of the session left installed (Ray, for one, sets its own), and the
    session's handlers are put back after it."""
    saved = _handlers()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGINT, saved[0])
    signal.signal(signal.SIGTERM, saved[1])


def _send(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.05)  # the handler runs between bytecodes of the main thread


def _handlers():
    return signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)


def test_raise_at_1_raises_at_once_and_check_raises_again():
    before = _handlers()
    with GracefulStop() as stop:
        with pytest.raises(Stopped, match="signal 15") as info:
            _send(signal.SIGTERM)
        assert info.value.signum == signal.SIGTERM and isinstance(info.value, KeyboardInterrupt)
        assert stop.requested and stop.signum == signal.SIGTERM
        with pytest.raises(Stopped) as again:  # where a C call swallowed the first one
            stop.check()
        assert again.value.signum == signal.SIGTERM
    assert _handlers() == before


def test_raise_at_2_first_signal_only_sets_the_flag():
    with GracefulStop(raise_at=2, message="second signal {signum}: stop") as stop:
        stop.check()  # nothing arrived yet
        _send(signal.SIGINT)
        assert stop.signum == signal.SIGINT and stop.received == 1
        with pytest.raises(Stopped, match="second signal 15: stop") as info:
            _send(signal.SIGTERM)
        assert info.value.signum == signal.SIGTERM and stop.signum == signal.SIGINT
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_raise_at_none_records_and_ignores():
    with GracefulStop(raise_at=None) as stop:
        _send(signal.SIGTERM)
        _send(signal.SIGINT)
    assert stop.signum == signal.SIGTERM and stop.received == 2


def test_only_the_chosen_signals_and_nested_stops_unwind_in_order():
    with GracefulStop(signals=(signal.SIGTERM,)) as outer:
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with GracefulStop(raise_at=None) as inner:
            _send(signal.SIGTERM)
        assert inner.signum == signal.SIGTERM and outer.signum is None
        with pytest.raises(Stopped):
            _send(signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_handler_installed_inside_and_left_there_stays():
    def mine(_s, _f):
        pass

    try:
        with GracefulStop():
            signal.signal(signal.SIGTERM, mine)
        assert signal.getsignal(signal.SIGTERM) is mine  # not ours: left alone
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # ours: taken back
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def test_outside_the_main_thread_nothing_is_installed():
    seen = []

    def worker():
        with GracefulStop() as stop:
            seen.append(_handlers())
        seen.append(stop.signum)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [(signal.default_int_handler, signal.SIG_DFL), None]


def test_stopped_pickles_with_its_signal():
    exc = pickle.loads(pickle.dumps(Stopped(15, "second signal 15")))
    assert isinstance(exc, Stopped) and exc.signum == 15 and str(exc) == "second signal 15"
    with pytest.raises(ValueError, match="raise_at"):
        GracefulStop(raise_at=3)


def test_run_guarded_exit_statuses(capsys):
    assert run_guarded("dtof x", lambda: None) == 0
    assert run_guarded("dtof x", lambda: 1) == 1

    def mistake():
        raise ConfigError("--count 0:\n  must be >= 1")

    assert run_guarded("dtof x", mistake) == 2
    assert capsys.readouterr().err == "dtof x: error: --count 0: must be >= 1\n"

    def terminated():
        _send(signal.SIGTERM)  # delivered like Ctrl-C while the command runs
        raise AssertionError("not interrupted")

    assert run_guarded("dtof x", terminated) == 128 + signal.SIGTERM
    assert "dtof x: interrupted by signal 15; the work in flight was discarded" in capsys.readouterr().err

    def ctrl_c():
        raise KeyboardInterrupt

    assert run_guarded("dtof x", ctrl_c) == 128 + signal.SIGINT
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_deferred_signals_act_after_the_block_through_the_handler_in_place():
    from frameio.stop import deferred_signals

    done = []
    with pytest.raises(Stopped) as info:
        with GracefulStop():
            with deferred_signals() as held:
                _send(signal.SIGTERM)  # GracefulStop would raise here, between the two steps
                done.append("rename")
                _send(signal.SIGINT)
                done.append("manifest line")
                assert held == [signal.SIGTERM, signal.SIGINT]
    assert done == ["rename", "manifest line"] and info.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # all put back
    with pytest.raises(KeyboardInterrupt):  # Python's own SIGINT handler, after the block
        with deferred_signals():
            _send(signal.SIGINT)
            done.append("after SIGINT")
    assert done[-1] == "after SIGINT"
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with deferred_signals(signals=(signal.SIGTERM,)) as held:  # an ignored signal stays ignored
        _send(signal.SIGTERM)
    assert held == [signal.SIGTERM]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN


def test_deferred_signals_hold_a_signal_the_kernel_gives_another_thread():
    """Python runs handlers in the main thread whichever thread took the signal, so the block
    holds even while workers run (a mask on the main thread alone would let this one through)."""
    from frameio.stop import deferred_signals

    with pytest.raises(KeyboardInterrupt):
        with deferred_signals() as held:
            t = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT))
            t.start()
            t.join()
            time.sleep(0.05)
            assert held == [signal.SIGINT]
