"""Library calls in a fresh interpreter, for the stages of a pipeline that must not share a process
with torch: bpy (the studio's render) never shares a process with torch, and Mitsuba's variant is
process-wide state (the simulator).

:func:`call_in_fresh_process` runs a function with ``multiprocessing``'s ``spawn`` start method: the
child imports only what the function needs and is gone afterwards, its stdout and stderr are this
process's, its result comes back through a pipe and its exception is raised here. No argv is built
and no command line is parsed: the function and its arguments are the library's.
"""

from __future__ import annotations

import re
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

_BLENDER_SCRIPTS = re.compile(r"[/\\]bpy[/\\][0-9][0-9.]*[/\\]scripts([/\\]|$)")
"""The folders ``import bpy`` adds to ``sys.path`` (``<site-packages>/bpy/<version>/scripts/...``)."""


def child_sys_path(paths: list[str]) -> list[str]:
    """``paths`` (a ``sys.path``) without the folders ``import bpy`` added: a spawned interpreter
    inherits its parent's ``sys.path``, and there ``scripts/modules`` would put Blender's inner
    ``bpy`` package ahead of the pip module, so ``import bpy`` would fail (no ``_bpy``)."""
    return [p for p in paths if not _BLENDER_SCRIPTS.search(str(p))]


def _child(conn, sys_path, fn, args, kwargs) -> None:
    sys.path[:] = sys_path
    try:
        result = (True, fn(*args, **kwargs))
    except BaseException as exc:  # noqa: BLE001 - every outcome goes back to the parent
        from frameio.errors import UserError

        if not isinstance(exc, (UserError, KeyboardInterrupt)):
            traceback.print_exc()  # the parent gets the exception, not the child's traceback
        result = (False, exc)
    try:
        conn.send(result)
    except Exception as exc:  # noqa: BLE001 - a result or exception that does not pickle
        conn.send((False, RuntimeError(f"{getattr(fn, '__qualname__', fn)}: {type(exc).__name__}: {exc}")))
    finally:
        conn.close()


def call_in_fresh_process(fn: Callable[..., Any], /, *args, **kwargs) -> Any:
    """``fn(*args, **kwargs)`` in a new interpreter (``fn`` and its arguments must pickle: a
    module-level function). Returns its result; an exception it raised is raised here, and a child
    that dies without an answer (a crash of the renderer) is a ``ChildProcessError``. The child
    gets this process's ``sys.path`` less what ``import bpy`` added (:func:`child_sys_path`), so a
    caller that has used bpy itself can still render in a fresh process. When this
    process is interrupted (Ctrl-C, SIGTERM) while it waits, the child gets 5 s to stop by itself
    (a Ctrl-C reaches it too), then SIGTERM (its graceful stop discards the work in flight)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    child_args = (send, child_sys_path(sys.path), fn, args, kwargs)
    proc = ctx.Process(target=_child, args=child_args, name=getattr(fn, "__qualname__", None))
    proc.start()
    send.close()
    try:
        try:
            ok, value = recv.recv()
        except EOFError:
            proc.join()
            name = getattr(fn, "__qualname__", fn)
            raise ChildProcessError(f"{name}: its process died with exit status {proc.exitcode}") from None
        proc.join()
    except BaseException:
        proc.join(timeout=5)  # a Ctrl-C reached the child too: let it discard its work itself
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=120)
            if proc.is_alive():
                proc.kill()
                proc.join()
        raise
    finally:
        recv.close()
    if ok:
        return value
    raise value


def render_dataset(**values) -> dict:
    """Render a batch in a fresh interpreter: :func:`studio.options.render` of
    :func:`studio.options.render_args` ``(**values)`` (the flags of ``dtof render`` by their
    names, e.g. ``recipe=``, ``count=``, ``out=``, ``samples=``; the rest at their defaults).
    Returns the batch's counts (``ok``, ``failed``, ``skipped``, ``busy``)."""
    from studio.options import render, render_args

    return call_in_fresh_process(render, render_args(**values))


def render_recipe(
    recipe: str, out: str | Path, count: int, seed: int, width: int, height: int, samples: int, **values
) -> dict:
    """:func:`render_dataset` of ``count`` frames of this repository's ``scenes/<recipe>.toml``
    into ``out``: frame seeds from ``seed``, ``width`` x ``height`` pixels, ``samples`` render samples
    per pixel; ``values`` are further flags of ``dtof render``. Returns the batch's counts."""
    scenes = Path(__file__).resolve().parent.parent / "scenes"
    return render_dataset(
        recipe=str(scenes / f"{recipe}.toml"),
        count=count,
        seed=seed,
        out=str(out),
        width=width,
        height=height,
        samples=samples,
        **values,
    )


def _simulate(dataset: str, preset: str, mode: str, frames: str | None, seed: int) -> int:
    from frameio.selection import parse_frame_selection
    from frameio.stop import GracefulStop
    from sensors.mitsuba.settings import RenderSettings
    from sensors.simulate import SimulationOptions, simulate_dataset

    options = SimulationOptions(render=RenderSettings(mode=mode, seed=seed), seed=seed)
    selection = None if frames is None else parse_frame_selection(frames)
    # As `dtof simulate`: the first SIGINT/SIGTERM lets the frame in flight finish (Mitsuba must
    # not be unwound from inside a JIT call), the second interrupts.
    with GracefulStop(raise_at=2) as stop:
        written = simulate_dataset(dataset, preset, options, frames=selection, stop=lambda: stop.signum)
    print(f"simulate {preset} ({mode}): wrote {len(written)} frame(s) under {dataset}", flush=True)
    return len(written)


def simulate_dataset_in_fresh_process(
    dataset: str, preset: str, mode: str, frames: str | None = None, seed: int = 0
) -> int:
    """:func:`sensors.simulate.simulate_dataset` of sensor ``preset`` in ``mode`` (the settings of
    ``dtof simulate --sensor PRESET --mode MODE --seed SEED [--frames FRAMES]``) in a fresh
    interpreter; returns the number of frames written."""
    return call_in_fresh_process(_simulate, str(dataset), preset, mode, frames, seed)
