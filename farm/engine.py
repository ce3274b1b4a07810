"""Run the frames of a :class:`Job` as tasks on a local process pool or on a Ray cluster.

A task is a few frames handed to one worker process, ``python -m farm.worker MODULE ARGS_JSON``,
which calls the library's ``MODULE.run(argparse.Namespace(**ARGS))`` as the single-process command
would (for ``dtof render`` that is :func:`studio.options.run` with ``--frames`` narrowed to the
task's frames).
The worker writes its frames itself, under the frame-folder rules of a local run (temporary
folder + rename, ``manifest.jsonl`` lines), so a Ray run and a local run of the same seeds write
the same bytes, and a worker that dies leaves no half-written frame behind.

The driver only schedules and checks: after each task it asks the job which of the task's frames
are finished (the folder or file is there). Frames that are not (the worker crashed, was killed,
its node was lost, or the frame itself failed) go back into the queue, at most ``retries`` more
times; after that the job records them as failed (``Job.on_failed``: a manifest line). One tqdm
bar counts frames over the whole run, with failures and retries.

Engines: ``local`` runs at most ``workers`` worker processes at once (threads of this process
wait on them; nothing heavy is imported here). ``ray`` submits each task as a Ray task (no
Ray-side retries: the retry policy is the one above) that starts the same worker process; without
an address a private local cluster of this machine's CPUs is started (``workers`` tasks at once)
and shut down at the end.

Threads: workers do not oversubscribe the cores. Each local worker (and each task of a private Ray
cluster) gets ``cores // workers`` threads (:func:`worker_threads`): the OpenMP/BLAS pools through
:data:`THREAD_ENV` (Dr.Jit's pool follows ``OMP_NUM_THREADS``: ``sensors.mitsuba.backend``), and
the job's own thread flag (``Job.threads_arg``, e.g. the render's ``--threads``) when it was left
at 0 = all; an explicit ``--threads N`` is kept. A Ray task asks
for as many CPUs (``num_cpus``) as threads it runs; on a cluster of nodes that is 1 unless
``--threads`` says more. Paths in the arguments must be valid on every node (a shared filesystem).
"""

from __future__ import annotations

import collections
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass, field
from pathlib import Path

ENGINES = ("local", "ray")
DEFAULT_RETRIES = 2
_ROOT = str(Path(__file__).resolve().parent.parent)
_LOG_TAIL = 4000


class EngineError(RuntimeError):
    """The engine cannot run at all (Ray missing, cluster unreachable, bad settings); one line."""


@dataclass(frozen=True)
class TaskResult:
    """What one task reports back to the driver."""

    returncode: int | None
    """Exit status of the worker process; None when the task was lost (worker or node died)."""
    seconds: float
    """Wall time of the task, s (0 when lost)."""
    log_tail: str = ""
    """The last characters of the worker's stdout and stderr."""
    error: str | None = None
    """Why the task was lost (e.g. Ray's WorkerCrashedError), else None."""

    def summary(self) -> str:
        """One line for a manifest record."""
        if self.returncode is None:
            return f"task lost: {self.error}"
        last = [ln for ln in self.log_tail.strip().splitlines() if ln.strip()]
        return f"worker exit status {self.returncode}" + (f": {last[-1][-300:]}" if last else "")


@dataclass
class Job:
    """A per-frame job the engine can split into tasks.

    ``split(frames)`` turns a list of frames into ``[(frames_covered, args), ...]``: the argument
    dicts (``argparse.Namespace`` fields, JSON-able) of the worker invocations that together do
    exactly those frames. ``is_done(frame)`` says whether a frame's output is complete on disk.
    ``on_failed(frame, error, attempts)`` records a frame given up on (a manifest line).
    """

    label: str
    """Shown on the progress bar, e.g. ``render renders/rooms``."""
    module: str
    """Module whose ``run(argparse.Namespace) -> int`` the worker calls (e.g. ``studio.cli``)."""
    frames: list[int]
    """Frame indices still to do (finished ones are left out by the job builder)."""
    split: Callable[[list[int]], list[tuple[list[int], dict]]]
    is_done: Callable[[int], bool]
    on_failed: Callable[[int, str, int], None]
    on_ok: Callable[[int, float], None] | None = None
    """Called once per frame that finished, with the task's wall time in s (optional)."""
    cleanup: Callable[[int], None] | None = None
    """Called for a frame once it is settled (done or given up): removes what a killed worker may
    have left of it (temporary folders), optional."""
    skipped: int = 0
    """Frames of the selection that were already finished (reported only)."""
    info: dict = field(default_factory=dict)
    threads_arg: str | None = None
    """Key of the worker arguments that sets the worker's CPU threads (``"threads"`` for renders,
    0 = all cores); the engine fills in each worker's share when it is 0 (:func:`worker_threads`)."""


def _die_with_parent() -> None:
    """Ask Linux to SIGTERM this process when its parent dies (a killed pool or Ray worker must not
    leave an orphan rendering into the dataset); a no-op elsewhere."""
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return


THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
"""Environment variables that size the thread pools of OpenMP (torch, Blender's libraries), MKL,
OpenBLAS (numpy, scipy) and numexpr in a worker; set to its share unless the user set them."""


def worker_threads(workers: int, cpus: int | None = None) -> int:
    """CPU threads of each of ``workers`` concurrent workers sharing ``cpus`` cores (default: this
    machine's): ``cpus // workers``, at least 1, so that together they use the cores once."""
    return max(1, int(cpus or os.cpu_count() or 1) // max(1, int(workers)))


def run_task(
    module: str, args: dict, cwd: str, pythonpath: str, timeout_s: float | None, threads: int | None = None
) -> TaskResult:
    """Run one worker process to completion (in a pool thread or inside a Ray task); ``threads``:
    its CPU thread budget (the :data:`THREAD_ENV` variables the user did not set), None = no limit."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (pythonpath, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    env["DTOF_FARM_PARENT"] = str(os.getpid())
    if threads:
        for name in THREAD_ENV:
            env.setdefault(name, str(int(threads)))
    cmd = [sys.executable, "-m", "farm.worker", module, json.dumps(args)]
    t0 = time.perf_counter()
    # Output goes to a file, not a pipe: a worker whose parent was killed must still be able to
    # write its last log lines while it discards the frame in progress (no broken pipe).
    with tempfile.TemporaryFile() as log:
        try:
            proc = subprocess.run(
                cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT, timeout=timeout_s, check=False
            )
            code, error = proc.returncode, None
        except subprocess.TimeoutExpired:
            code, error = None, f"timed out after {timeout_s} s"
        log.seek(max(0, log.seek(0, os.SEEK_END) - _LOG_TAIL))
        tail = log.read().decode("utf-8", "replace")
    return TaskResult(code, time.perf_counter() - t0, tail, error)


def chunks(frames: list[int], size: int) -> list[list[int]]:
    return [frames[i : i + size] for i in range(0, len(frames), size)]


def task_size(n_frames: int, workers: int, tasks_per_worker: int = 4, max_frames: int = 16) -> int:
    """Frames per task: about ``tasks_per_worker`` tasks per worker (load balance, fine-grained
    retries), at most ``max_frames`` (each task pays one process start-up)."""
    return max(1, min(max_frames, math.ceil(n_frames / max(1, workers * tasks_per_worker))))


class _LocalBackend:
    name = "local"

    def __init__(self, workers: int):
        self.workers = workers
        self.threads = worker_threads(workers)
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="farm")

    def submit(self, spec: tuple, threads: int):
        return self._pool.submit(run_task, *spec, threads)

    def wait(self, handles: Iterable) -> tuple[object, TaskResult]:
        done, _ = futures_wait(list(handles), return_when=FIRST_COMPLETED)
        handle = next(iter(done))
        try:
            return handle, handle.result()
        except Exception as exc:  # noqa: BLE001 - a failed task is retried, not fatal
            return handle, TaskResult(None, 0.0, "", f"{type(exc).__name__}: {exc}")

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _RayBackend:
    name = "ray"

    def __init__(self, workers: int | None, address: str | None):
        try:
            import ray
        except ImportError:
            raise EngineError(
                "--engine ray: Ray is not installed (pip install 'ray==2.60.0'); use --engine local"
            ) from None
        import logging

        self._ray = ray
        self._owns = address is None
        if address is not None:
            _check_reachable(address)
        try:
            if address is None:
                ray.init(
                    num_cpus=os.cpu_count() or 1,  # this machine; --workers limits the tasks at once
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level=logging.WARNING,
                )
            else:
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError...
            where = f"the Ray cluster at {address!r}" if address else "a local Ray cluster"
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise EngineError(
                f"--engine ray: cannot start or reach {where} ({msg}); use --engine local"
            ) from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(workers, cpus) if workers else cpus)
        # A private cluster is this machine: its cores are shared out among the workers as locally
        # (2 workers on 16 cores: 8 threads each). On a cluster of nodes a task is one CPU (Ray
        # packs as many per node as the node has).
        self.threads = worker_threads(self.workers, cpus) if self._owns else 1
        self._remote = ray.remote(max_retries=0)(run_task)

    def submit(self, spec: tuple, threads: int):
        # The task asks Ray for as many CPUs as threads it runs, so Ray never stacks more threads
        # on a node than it has cores.
        return self._remote.options(num_cpus=threads).remote(*spec, threads)

    def wait(self, handles: Iterable) -> tuple[object, TaskResult]:
        ready, _ = self._ray.wait(list(handles), num_returns=1)
        handle = ready[0]
        try:
            return handle, self._ray.get(handle)
        except self._ray.exceptions.RayError as exc:  # worker crashed or killed, node lost
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            return handle, TaskResult(None, 0.0, "", f"{type(exc).__name__}: {first[:300]}")

    def close(self) -> None:
        if self._owns:
            self._ray.shutdown()


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a cluster address nobody listens on (``ray.init`` itself retries for minutes)."""
    import socket

    if address == "auto":
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise EngineError(f"--address {address!r}: expected HOST:PORT (or ray://HOST:PORT, or auto)")
    try:
        with socket.create_connection(
            (host.strip("[]") or "127.0.0.1", int(port)), timeout=timeout_s
        ) as conn:
            reply = _grpc_reply(conn, timeout_s)
    except OSError as exc:
        raise EngineError(
            f"--engine ray: cannot reach the Ray cluster at {address!r} ({exc.strerror or exc}); "
            "start it with `ray start --head` or use --engine local"
        ) from None
    if reply:
        raise EngineError(
            f"--engine ray: {address!r} answers but is not a Ray cluster ({reply}); give the head "
            "node's GCS address (`ray start --head` prints it, port 6379 by default) or use --engine local"
        )


_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
"""The HTTP/2 client preface and an empty SETTINGS frame."""


def _grpc_reply(conn, timeout_s: float) -> str:
    """``""`` when the server on ``conn`` speaks gRPC (HTTP/2) as Ray's GCS and Ray Client servers
    do, else what it did instead. Something else listening there (another service) would make
    ``ray.init`` retry for minutes. Not checked with ``RAY_USE_TLS`` (the server then wants TLS)."""
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return ""
    deadline = time.monotonic() + timeout_s
    data = b""
    try:
        conn.sendall(_HTTP2_HELLO)
        while len(data) < 9:
            conn.settimeout(max(0.01, deadline - time.monotonic()))
            chunk = conn.recv(9 - len(data))
            if not chunk:
                break
            data += chunk
    except TimeoutError:
        return f"no HTTP/2 reply within {timeout_s:g} s" if not data else f"it sent {data!r}"
    except (ConnectionResetError, BrokenPipeError):
        return f"it sent {data!r}, then closed the connection" if data else "it closed the connection"
    except OSError as exc:
        return f"the connection failed: {exc.strerror or exc}"
    if len(data) == 9 and data[3] == 4:  # a SETTINGS frame: an HTTP/2 server
        return ""
    return f"it sent {data!r}, not an HTTP/2 SETTINGS frame" if data else "it closed the connection"


def _backend(engine: str, workers: int | None, address: str | None):
    if engine not in ENGINES:
        raise EngineError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if workers is not None and workers < 1:
        raise EngineError(f"--workers {workers}: must be >= 1")
    if engine == "local":
        if address:
            raise EngineError("--address is only for --engine ray")
        return _LocalBackend(workers or os.cpu_count() or 1)
    return _RayBackend(workers, address)


def run_job(
    job: Job,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retries: int = DEFAULT_RETRIES,
    frames_per_task: int | None = None,
    timeout_s: float | None = None,
    progress: bool = True,
) -> dict:
    """Do every frame of ``job``; returns ``{"ok", "failed", "retried", "skipped", "workers",
    "threads_per_worker", "seconds"}``. ``retries`` >= 0 extra attempts per frame; ``timeout_s``
    per task (None: none)."""
    from tqdm import tqdm

    if retries < 0:
        raise EngineError(f"--retries {retries}: must be >= 0")
    frames = sorted(set(job.frames))
    counts = {"ok": 0, "failed": 0, "retried": 0, "skipped": job.skipped, "workers": 0, "seconds": 0.0}
    counts["threads_per_worker"] = 0
    if not frames:
        return counts
    t0 = time.perf_counter()
    backend = _backend(engine, workers, address)
    counts["workers"] = backend.workers
    counts["threads_per_worker"] = backend.threads  # the share; a job's explicit --threads may differ
    size = frames_per_task or task_size(len(frames), backend.workers)
    pending = collections.deque(chunks(frames, size))
    attempts: collections.Counter[int] = collections.Counter()
    inflight: dict = {}
    bar = tqdm(
        total=len(frames),
        desc=f"{job.label} [{backend.name} x{backend.workers}]",
        unit="frame",
        disable=not progress,
        dynamic_ncols=True,
    )
    try:
        while pending or inflight:
            while pending and len(inflight) < backend.workers:
                for covered, args in job.split(pending.popleft()):
                    threads = backend.threads
                    if job.threads_arg:
                        asked = int(args.get(job.threads_arg) or 0)  # --threads N wins over the share
                        threads = asked or threads
                        args = {**args, job.threads_arg: threads}
                    spec = (job.module, args, os.getcwd(), _ROOT, timeout_s)
                    inflight[backend.submit(spec, threads)] = covered
            handle, result = backend.wait(inflight)
            missing = []
            for f in inflight.pop(handle):
                done = job.is_done(f)
                if job.cleanup and (done or attempts[f] >= retries):
                    job.cleanup(f)
                if done:
                    counts["ok"] += 1
                    bar.update(1)
                    if job.on_ok:
                        job.on_ok(f, result.seconds)
                    continue
                attempts[f] += 1
                if attempts[f] > retries:
                    job.on_failed(f, result.summary(), attempts[f])
                    counts["failed"] += 1
                    bar.update(1)
                else:
                    missing.append(f)
            if missing:
                counts["retried"] += len(missing)
                pending.extend(chunks(missing, size))
            bar.set_postfix(failed=counts["failed"], retried=counts["retried"])
    finally:
        bar.close()
        backend.close()
    counts["seconds"] = round(time.perf_counter() - t0, 3)
    return counts
