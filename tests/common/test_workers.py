"""Worker processes (common.workers).

Results in order, the first error at once, the caller's directory and environment, and no worker
outliving the process that started it.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # exited, not yet reaped by whoever inherited it


def _orphan_workers(tmp_path: Path, guard: bool) -> list[int]:
    """Start two loky workers, each busy with a task; SIGKILL their parent; return the workers' pids."""
    pidfiles = [tmp_path / f"worker-{guard}-{k}.pid" for k in range(2)]
    script = textwrap.dedent(f"""
        import os, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from joblib import Parallel, delayed

        def work(path, guard):
            if guard:
                from common.workers import exit_with_parent
                exit_with_parent(poll_s=0.1)
            with open(path + ".tmp", "w") as f:
                f.write(str(os.getpid()))
            os.replace(path + ".tmp", path)
            time.sleep(30)

        Parallel(n_jobs=2, backend="loky")(delayed(work)(p, {guard}) for p in {[str(p) for p in pidfiles]!r})
    """)
    return _kill_once_started([sys.executable, "-c", script], pidfiles)


def _kill_once_started(command: list[str], pidfiles: list[Path]) -> list[int]:
    """Run ``command`` (a parent of workers); SIGKILL it once every worker wrote its pid; the workers' pids."""
    parent = subprocess.Popen(command, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not all(p.is_file() for p in pidfiles):
            assert parent.poll() is None and time.monotonic() < deadline, "the workers never started"
            time.sleep(0.2)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    return [int(p.read_text()) for p in pidfiles]


def test_a_worker_exits_when_its_parent_is_killed_and_would_not_otherwise(tmp_path):
    guarded = _orphan_workers(tmp_path, guard=True)
    unguarded = _orphan_workers(tmp_path, guard=False)
    try:
        deadline = time.monotonic() + 10
        while not all(map(_gone, guarded)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(map(_gone, guarded)), "a guarded worker outlived its parent"
        assert not any(map(_gone, unguarded))  # the control: plain loky workers carry on as orphans
    finally:
        for pid in guarded + unguarded:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


def _write_pid_and_sleep(path: str, seconds: float) -> int:
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(seconds)
    return os.getpid()


def _fail_once_started(path: str) -> None:
    deadline = time.monotonic() + 60
    while not Path(path).is_file() and time.monotonic() < deadline:  # the other task is running
        time.sleep(0.05)
    raise ValueError(f"failed while {Path(path).name} runs")


def _where_and_threads(key: str) -> tuple:
    import numpy as np  # noqa: F401  (imported in the fork server already)

    return os.getcwd(), os.environ.get(key), os.environ.get("OMP_NUM_THREADS"), "numpy" in sys.modules


def _frozen() -> int:
    import gc

    return gc.get_freeze_count()


def test_in_workers_returns_in_order_in_the_callers_directory_and_environment(tmp_path, monkeypatch):
    from common.workers import in_workers

    monkeypatch.chdir(tmp_path)  # after any earlier test started the fork server elsewhere
    monkeypatch.setenv("BRAILLE_TWIN_TEST_KEY", "here")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    got = in_workers(2, _where_and_threads, [("BRAILLE_TWIN_TEST_KEY",)] * 3)
    assert got == [(str(tmp_path), "here", "1", True)] * 3  # BLAS/OpenMP pools pinned to one thread
    assert os.environ.get("OMP_NUM_THREADS") is None  # this process's environment is left as it was
    # the fork server alone carries the marker of common._forkserver_exit: not this process, not a task
    from multiprocessing import forkserver

    from common._forkserver_exit import MARKER

    server = Path(f"/proc/{forkserver._forkserver._forkserver_pid}/environ").read_bytes().split(b"\0")
    assert f"{MARKER}=1".encode() in server and MARKER not in os.environ
    assert in_workers(2, _where_and_threads, [(MARKER,)] * 2) == [(str(tmp_path), None, "1", True)] * 2
    # a worker's collections skip what the server imported: its objects are frozen (torch alone makes
    # ≈ 100,000), this process's are not
    import gc

    assert all(n > 100_000 for n in in_workers(2, _frozen, [()] * 2)) and gc.get_freeze_count() == 0
    seen = []
    got = in_workers(2, _write_pid_and_sleep, [(str(tmp_path / f"p{k}"), 0.0) for k in range(3)],
                     on_result=lambda k, pid: seen.append((k, pid)))
    assert got == [int((tmp_path / f"p{k}").read_text()) for k in range(3)]
    assert sorted(seen) == list(enumerate(got))  # each result reported once, as it came


def test_in_workers_raises_the_first_error_at_once_and_stops_the_other_workers(tmp_path):
    from common.workers import in_workers

    pidfile = tmp_path / "sleeper.pid"
    try:
        in_workers(2, _sleep_or_fail, [(str(pidfile), "sleep"), (str(pidfile), "fail")])
    except ValueError as err:
        assert "failed while sleeper.pid runs" in str(err)
    else:
        raise AssertionError("in_workers did not raise the worker's error")
    assert _gone(int(pidfile.read_text()))  # the 60 s task was stopped, not waited for


def _sleep_or_fail(path: str, what: str):
    return _write_pid_and_sleep(path, 60) if what == "sleep" else _fail_once_started(path)


def test_in_workers_workers_exit_when_their_parent_is_killed(tmp_path):
    pidfiles = [tmp_path / f"worker-{k}.pid" for k in range(2)]
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(ROOT)!r}, {str(Path(__file__).parent)!r}]
        if __name__ == "__main__":
            from common.workers import in_workers
            from test_workers import _write_pid_and_sleep
            in_workers(2, _write_pid_and_sleep, [(p, 60) for p in {[str(p) for p in pidfiles]!r}])
    """)
    (tmp_path / "parent.py").write_text(script)
    workers = _kill_once_started([sys.executable, str(tmp_path / "parent.py")], pidfiles)
    try:
        deadline = time.monotonic() + 10
        while not all(map(_gone, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(map(_gone, workers)), "a worker outlived its parent"
    finally:
        for pid in workers:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


def _nested_in_workers(path: str) -> list[int]:
    from common.workers import in_workers

    return in_workers(2, _write_pid_and_sleep, [(f"{path}-{k}", 0.0) for k in range(2)])


def test_in_workers_runs_inside_a_loky_worker_and_the_process_exits(tmp_path):
    """A Hydra joblib multirun's job is a loky worker: its own workers start there, and everything exits."""
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(ROOT)!r}, {str(Path(__file__).parent)!r}]
        if __name__ == "__main__":
            from joblib import Parallel, delayed
            from test_workers import _nested_in_workers
            got = Parallel(n_jobs=2, backend="loky")(delayed(_nested_in_workers)({str(tmp_path)!r} + f"/j{{j}}")
                                                     for j in range(2))
            print(got)
    """)
    (tmp_path / "multirun.py").write_text(script)
    proc = subprocess.run([sys.executable, str(tmp_path / "multirun.py")], capture_output=True, text=True,
                          timeout=120)  # a job's pool that outlived it kept the process from exiting once
    assert proc.returncode == 0, proc.stderr[-2000:]
    want = [[int((tmp_path / f"j{j}-{k}").read_text()) for k in range(2)] for j in range(2)]
    assert proc.stdout.strip() == str(want)


def test_the_fork_server_leaves_without_the_interpreters_clean_up_and_nothing_else_does():
    """common._forkserver_exit: with the server's marker a process freezes its objects and exits (0) first.

    Frozen for the garbage collector, and out before its earlier exit handlers; without the marker neither.
    """
    from common._forkserver_exit import MARKER

    script = ("import atexit, gc\natexit.register(print, 'clean-up')\nimport common._forkserver_exit\n"
              "print('done', gc.get_freeze_count() > 0)")
    for marker, want in (("1", "done True\n"), (None, "done False\nclean-up\n")):
        env = {k: v for k, v in os.environ.items() if k != MARKER} | ({MARKER: marker} if marker else {})
        proc = subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 0 and proc.stdout == want, proc.stderr[-500:]


def test_jobs_hint_reads_the_worker_count_from_a_command_line_before_hydra_does():
    from common.workers import jobs_hint
    from learn.pipeline import _workers

    assert jobs_hint([], 2) == 2 and jobs_hint(["jobs=1"], 2) == 1 and jobs_hint(["++jobs=3", "seed=1"], 2) == 3
    assert jobs_hint(["jobs=1", "jobs=4"], 2) == 4  # the last override wins, as in Hydra
    assert jobs_hint(["jobs=${oc.env:N}"], 2) == 2 and jobs_hint(["read.jobs=1"], 2) == 2  # not ours to read
    for flag in (["-m", "seed=1,2"], ["--multirun"], ["--cfg", "job"], ["--cfg=job"], ["--help"], ["-c", "all"]):
        assert jobs_hint([*flag, "jobs=2"], 2) == 0, flag  # no job runs in this process
    assert _workers([]) == 2 and _workers(["read.jobs=6"]) == 6 and _workers(["collect.jobs=3", "read.jobs=1"]) == 3
    assert _workers(["-m", "read.seed=0,1"]) == 0
