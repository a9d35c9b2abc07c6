"""Worker processes, forked from a server that has imported the heavy libraries; they die with their parent.

The collection's shards, the reading's plates and the decoding's chunks are shared out over worker
processes (:func:`in_workers`). They come from multiprocessing's *fork server*: a process started
once, as early as the app knows it will need workers (:func:`prestart`), that imports torch,
torchvision, OpenCV, PyBullet, trimesh, numba and scipy (:data:`PRELOAD`, ≈ 4 s) while this process
goes on with its own start-up, and then forks each worker from that state — a worker begins work
in milliseconds instead of importing for ≈ 5 s on every core. The server itself is single-threaded
(checked: one thread after its imports) and has run nothing but imports (no OpenMP region, no
recording stream: rerun is imported by the workers themselves), which is what makes forking it
safe; its environment pins the BLAS and OpenMP pools of the workers to one thread (each task sets
torch's and OpenCV's threads itself), so a worker's numbers do not depend on how many cores the
machine has. The pool of workers is kept for the next call with as many. The server freezes its
imports' objects for the garbage collector before it forks (:mod:`common._forkserver_exit`), so that a
worker's collections do not walk them; and when the app exits, it leaves without the interpreter's
clean-up (the same module: ≈ 1 s less that a pipe reading the app's output waits for). A console
script starts the server before Hydra composes its config (:func:`common.app.hydra_main`'s
``workers``, from :func:`jobs_hint` of the command line).

Ctrl-C reaches the whole process group and stops them all; a signal to the parent alone (a
scheduler's SIGTERM, an out-of-memory kill, ``kill <pid>``) does not: each worker would finish its
task as an orphan — holding a shard's lock, writing into a folder that a re-run is about to clear or
check. So each worker watches the process that asked for it (:func:`exit_with_parent`) and exits
with it. Every file they write is written atomically (:mod:`common.io`), so a worker that exits at
any moment loses only the piece in flight (a group, a line), which the re-run redoes.

As with any multiprocessing start method other than fork, a script that calls :func:`in_workers` must
guard its top level with ``if __name__ == "__main__":`` (the console scripts and ``python -m`` do).
"""

from __future__ import annotations

import multiprocessing
import os
import select
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from common._forkserver_exit import MARKER as SERVER_MARKER  # set in the server's environment only

# What the fork server imports before it forks a worker: the third-party libraries whose imports
# dominate a worker's start (torch 2.1 s, torchvision 1.6 s of which torch._dynamo 1.5 s, trimesh
# 0.5 s, ...). Not rerun (its import starts threads) and nothing that loads pyarrow (jemalloc's
# background thread): a process is forked safely only while it has no threads that hold locks.
PRELOAD = ("numpy", "scipy.fft", "scipy.ndimage", "scipy.spatial.transform", "cv2", "pybullet", "trimesh",
           "numba", "torch", "torchvision", "common._forkserver_exit")  # the last: freezes them, and exits at once
# The thread pools a worker's environment pins to one thread (BLAS, OpenMP, numba's).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")


_watched_parent: int | None = None
_context = None
_context_lock = threading.RLock()
_executors: dict[int, ProcessPoolExecutor] = {}  # kept pools by size (:func:`in_workers`)


# Hydra's flags under which a command runs no job in this process (a multirun's jobs run in the
# launcher's processes) or none at all (help, the config printed, shell completion).
NO_LOCAL_JOB = frozenset({"-m", "--multirun", "-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info", "-p",
                          "--package", "-sc", "--shell-completion"})


def jobs_hint(argv: list[str], default: int, key: str = "jobs") -> int:
    """The worker count a command line asks for, read before Hydra composes its config (0: none here).

    The last ``key=N`` override (``+``/``++`` prefixes too) wins, else ``default``; a Hydra flag of
    :data:`NO_LOCAL_JOB` gives 0. A guess that only says when to :func:`prestart`: a config file or a
    value that is not an integer can make it wrong, which costs at most an idle fork server (or the
    start-up it would have saved); the app still calls :func:`prestart` with its composed config.
    """
    n = int(default)
    for arg in argv:
        if arg.split("=", 1)[0] in NO_LOCAL_JOB:  # a flag, or its --flag=value form
            return 0
        name, sep, value = arg.partition("=")
        if sep and name.lstrip("+") == key:
            try:
                n = int(value)
            except ValueError:
                pass
    return n


def prestart(n_jobs: int) -> None:
    """Start the fork server now if ``n_jobs`` > 1, so that it imports while this process goes on.

    Idempotent; :func:`in_workers` starts it too. Call it as early as an app knows its ``jobs``. Not
    in a worker process (a Hydra joblib multirun's job: :func:`in_workers` uses loky's workers there).
    """
    if n_jobs > 1 and multiprocessing.parent_process() is None:
        _fork_server()


def _fork_server():
    """The forkserver context, its server started (once per process) with :data:`PRELOAD`."""
    global _context
    with _context_lock:
        if _context is None:
            from multiprocessing import forkserver

            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(list(PRELOAD))
            server_env = (*THREAD_VARS, SERVER_MARKER)
            saved = {k: os.environ.get(k) for k in server_env}
            os.environ.update(dict.fromkeys(server_env, "1"))  # the server's environment, and so its workers'
            try:
                forkserver.ensure_running()
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            _context = ctx
        return _context


def exit_with_parent(poll_s: float = 0.5, parent: int | None = None) -> None:
    """Make this process exit (status 3) when its parent dies; idempotent.

    ``parent``: the pid to watch (a worker's is the process that called :func:`in_workers`, not the
    fork server that forked it); ``None`` watches ``os.getppid()``. A daemon thread waits on a pidfd of
    the parent where Linux has one, else compares ``os.getppid()`` with the parent every ``poll_s`` (an
    orphan is re-parented, to init or a subreaper) or, for a given pid, checks that it still exists.
    Then it exits with ``os._exit``: no clean-up runs, so nothing half-done is flushed under a final
    name (a recording stays ``*.partial.rrd``).
    """
    global _watched_parent
    if _watched_parent is not None:
        return
    by_ppid = parent is None
    _watched_parent = parent = os.getppid() if by_ppid else int(parent)
    try:
        pidfd = os.pidfd_open(parent)
    except (AttributeError, OSError):  # not Linux ≥ 5.3, or the parent is already gone
        pidfd = None

    def alive() -> bool:
        if by_ppid:
            return os.getppid() == parent
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True

    def watch() -> None:
        if pidfd is not None:
            select.select([pidfd], [], [])  # readable once the process has exited
        else:
            while alive():
                time.sleep(poll_s)
        os._exit(3)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _guarded(fn: Callable, args: tuple, caller: int, cwd: str, env: dict[str, str]):
    """``fn(*args)`` in the caller's working directory and environment (the server's are those of its start)."""
    exit_with_parent(parent=caller)
    os.chdir(cwd)
    for key in set(os.environ) - set(env) - set(THREAD_VARS):
        del os.environ[key]
    os.environ.update(env)
    return fn(*args)


def _stop(executor: ProcessPoolExecutor) -> None:
    """Terminate the executor's workers (tasks still running included) and shut it down."""
    terminate = getattr(executor, "terminate_workers", None)  # Python ≥ 3.14
    if terminate is not None:
        terminate()
    else:
        for proc in list((getattr(executor, "_processes", None) or {}).values()):
            proc.terminate()
    executor.shutdown(wait=True, cancel_futures=True)


def _executor(n: int, fresh: bool = False) -> ProcessPoolExecutor:
    """The pool of ``n`` workers, kept between calls (so are their imports and caches); a new one if ``fresh``."""
    with _context_lock:
        executor = _executors.get(n)
        if executor is None or fresh:
            executor = _executors[n] = ProcessPoolExecutor(max_workers=n, mp_context=_fork_server())
        return executor


def _in_loky_workers(n: int, fn: Callable, calls: list[tuple], on_result) -> list:
    """:func:`in_workers` from inside a worker process (a Hydra joblib multirun's job): joblib's loky workers.

    A fork server and a kept pool started there kept the job's process from exiting at the end of a
    multirun (reproduced); loky's nested workers do not. They import for themselves (no fork server).
    """
    from joblib import Parallel, delayed

    out = Parallel(n_jobs=n, backend="loky")(delayed(_guarded_by_ppid)(fn, args) for args in calls)
    for k, got in enumerate(out):
        if on_result is not None:
            on_result(k, got)
    return out


def _guarded_by_ppid(fn: Callable, args: tuple):
    exit_with_parent()
    return fn(*args)


def in_workers(n_jobs: int, fn: Callable, calls: Iterable[tuple],
               on_result: Callable[[int, Any], None] | None = None) -> list:
    """``[fn(*args) for args in calls]`` on ``n_jobs`` worker processes (see the module docstring), in order.

    ``on_result(k, result)``, if given, is called here as each call finishes (in the order they do).
    The workers stay for the next call with as many (a pipeline's stages: what a worker has imported
    and cached, a decoder's lexicons say, it keeps).

    ``fn`` and the arguments must pickle (a module-level function); it runs in this process's working
    directory and environment (but for :data:`THREAD_VARS`). Called from a worker process itself (a
    Hydra joblib multirun's job), it uses joblib's loky workers instead (:func:`_in_loky_workers`).
    The first of ``fn``'s exceptions to happen is raised here as soon as it happens, and the other
    workers are stopped (so is a worker's death: ``concurrent.futures.process.BrokenProcessPool``;
    and an interrupt of this process).
    """
    calls = [tuple(args) for args in calls]
    n = max(1, min(n_jobs, len(calls)))
    if multiprocessing.parent_process() is not None:
        return _in_loky_workers(n, fn, calls, on_result)
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    task = (os.getpid(), os.getcwd(), env)
    executor = _executor(n)
    try:
        try:
            futures = [executor.submit(_guarded, fn, args, *task) for args in calls]
        except BrokenProcessPool:  # a worker of the kept pool died since its last call
            executor = _executor(n, fresh=True)
            futures = [executor.submit(_guarded, fn, args, *task) for args in calls]
        index = {f: k for k, f in enumerate(futures)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED if on_result else FIRST_EXCEPTION)
            failed = sorted((f for f in done if f.exception() is not None), key=index.get)
            if failed:
                raise failed[0].exception()
            if on_result is not None:
                for f in sorted(done, key=index.get):
                    on_result(index[f], f.result())
        return [f.result() for f in futures]
    except BaseException:
        with _context_lock:
            if _executors.get(n) is executor:
                del _executors[n]
        _stop(executor)
        raise
