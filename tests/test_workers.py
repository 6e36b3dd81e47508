"""Worker pools end with their parent (``sb3_br.zoo.workers``): SIGTERM and ``kill -9`` leave no process behind."""

from __future__ import annotations

import glob
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest
from zoo_helpers import ROOT, cli_env

from sb3_br.common.parent_watch import set_parent_death_signal

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree from /proc")

# A parent whose workers sleep for ten minutes: each worker marks itself in the folder once busy.
PARENT = """
import os, pathlib, sys, time
from sb3_br.zoo.workers import worker_pool

def task(folder):
    pathlib.Path(folder, str(os.getpid())).touch()
    time.sleep(600)

if __name__ == "__main__":
    folder, n, use_prctl = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1"
    with worker_pool(n, use_prctl=use_prctl) as pool:
        for future in [pool.submit(task, folder) for _ in range(n)]:
            future.result()
"""
N_WORKERS = 2
TIMEOUT_S = 60.0  # generous: the two cores are shared; only "gone at all" is asserted, not how fast


def _stat(pid: int) -> list[str] | None:
    """Fields of ``/proc/<pid>/stat`` after the command name (state first), ``None`` when the pid is free."""
    try:
        text = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text[text.rindex(")") + 2 :].split()


def children(pid: int) -> dict[int, str]:
    """Live children of ``pid`` as {pid: start time} (the start time tells a reused pid apart)."""
    files = glob.glob(f"/proc/{pid}/task/*/children")
    if files:
        pids = {int(p) for f in files for p in pathlib.Path(f).read_text().split()}
    else:  # a kernel without CONFIG_PROC_CHILDREN
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
        pids = {int(p) for p in out.split()}
    found = {}
    for child in pids:
        fields = _stat(child)
        if fields is not None:
            found[child] = fields[19]
    return found


def alive(pid: int, start: str) -> bool:
    """Whether that very process still runs (an unreaped zombie has ended: orphans may wait for a reaper)."""
    fields = _stat(pid)
    return fields is not None and fields[19] == start and fields[0] not in "ZXx"


def wait_until(condition, timeout: float = TIMEOUT_S, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"still waiting after {timeout:.0f} s: {what}")
        time.sleep(0.1)


def start_parent(tmp_path: pathlib.Path, use_prctl: bool) -> tuple[subprocess.Popen, dict[int, str]]:
    """Start the parent script and wait until its workers are busy; returns it and its children."""
    script, ready = tmp_path / "parent.py", tmp_path / "ready"
    script.write_text(PARENT)
    ready.mkdir()
    proc = subprocess.Popen([sys.executable, str(script), str(ready), str(N_WORKERS), str(int(use_prctl))],
                            cwd=ROOT, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def busy() -> bool:
        if proc.poll() is not None:
            pytest.fail(f"the parent ended early ({proc.returncode}): {proc.communicate()[1]}")
        return len(list(ready.iterdir())) == N_WORKERS

    wait_until(busy, what="workers to start")
    kids = children(proc.pid)
    workers = {int(p.name) for p in ready.iterdir()}
    assert workers <= set(kids), (workers, kids)  # the workers are the parent's own children
    return proc, kids


def kill_and_check(proc: subprocess.Popen, kids: dict[int, str], signum: int) -> int:
    """Send ``signum`` to the parent; every child it had must end. Returns the parent's status."""
    try:
        os.kill(proc.pid, signum)
        status = proc.wait(timeout=TIMEOUT_S)
        wait_until(lambda: not any(alive(pid, start) for pid, start in kids.items()),
                   what=f"children {sorted(pid for pid, s in kids.items() if alive(pid, s))} to end")
        return status
    finally:  # never leave a sleeping process behind, whatever failed
        for pid, start in kids.items():
            if alive(pid, start):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def test_sigterm_to_the_parent_ends_its_workers_and_exits_143(tmp_path: pathlib.Path):
    # Without prctl, so the workers end because the parent's handler terminated them (or, at
    # worst, because their watch saw it gone) and the status shows the handler ran.
    proc, kids = start_parent(tmp_path, use_prctl=False)
    assert kill_and_check(proc, kids, signal.SIGTERM) == 128 + signal.SIGTERM


def test_kill_9_of_the_parent_ends_its_workers(tmp_path: pathlib.Path):
    proc, kids = start_parent(tmp_path, use_prctl=True)
    assert kill_and_check(proc, kids, signal.SIGKILL) == -signal.SIGKILL


def test_kill_9_without_prctl_the_watch_thread_ends_the_workers(tmp_path: pathlib.Path):
    """The portable path alone: each worker's thread sees ``os.getppid()`` change and exits."""
    proc, kids = start_parent(tmp_path, use_prctl=False)
    assert kill_and_check(proc, kids, signal.SIGKILL) == -signal.SIGKILL


def test_parent_death_signal_is_accepted_on_linux():
    assert set_parent_death_signal(signal.SIGTERM)


def _spawned_workers(pid: int) -> dict[int, str]:
    """The pool workers among the children of ``pid`` (not multiprocessing's resource tracker)."""
    found = {}
    for child, start in children(pid).items():
        try:
            cmdline = pathlib.Path(f"/proc/{child}/cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if "spawn_main" in cmdline:
            found[child] = start
    return found


def test_kill_9_of_optimize_n_jobs_leaves_no_worker(tmp_path: pathlib.Path):
    """``sb3-br train -optimize --n-jobs 2``, killed while both workers train a trial."""
    import optuna

    url = f"sqlite:///{tmp_path / 'study.db'}"
    args = ["train", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "-n", "1000000", "-f", "logs",
            "-optimize", "--n-jobs", "2", "--n-trials", "2", "--pruner", "none", "--sampler", "random",
            "--storage", url, "--study-name", "s", "--seed", "0"]
    proc = subprocess.Popen([sys.executable, "-m", "sb3_br.zoo", *args], cwd=tmp_path, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def running() -> bool:
        if proc.poll() is not None:
            pytest.fail(f"the tuning ended early ({proc.returncode}): {proc.communicate()[1]}")
        if not (tmp_path / "study.db").is_file():
            return False
        try:
            trials = optuna.load_study(study_name="s", storage=url).trials
        except Exception:  # the study is not created yet
            return False
        return sum(t.state.name == "RUNNING" for t in trials) == 2

    try:
        wait_until(running, timeout=120, what="both workers to run a trial")
        kids = children(proc.pid)
        assert len(_spawned_workers(proc.pid)) == 2, kids
    except BaseException:
        proc.kill()
        proc.communicate()
        raise
    assert kill_and_check(proc, kids, signal.SIGKILL) == -signal.SIGKILL


def test_sigterm_to_reproduce_n_jobs_ends_its_runs_and_exits_143(tmp_path: pathlib.Path):
    """``sb3-br reproduce --n-jobs 2`` at the full budget, stopped with SIGTERM while two runs train."""
    args = ["reproduce", "-f", "out", "--algos", "br_td3-d", "--seeds", "0", "1", "--goals", "random",
            "--n-jobs", "2"]
    proc = subprocess.Popen([sys.executable, "-m", "sb3_br.zoo", *args], cwd=tmp_path, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def training() -> bool:
        if proc.poll() is not None:
            pytest.fail(f"reproduce ended early ({proc.returncode}): {proc.communicate()[1]}")
        # Each run writes its config into its folder once its team is built, just before it trains.
        return len(list(tmp_path.glob("out/runs/*/*/seed_*/*/config.yml"))) == 2

    try:
        wait_until(training, timeout=120, what="both runs to start training")
        kids = children(proc.pid)
        assert len(_spawned_workers(proc.pid)) == 2, kids
    except BaseException:
        proc.kill()
        proc.communicate()
        raise
    assert kill_and_check(proc, kids, signal.SIGTERM) == 128 + signal.SIGTERM
    assert not list(tmp_path.glob("out/runs/*/*/seed_*/done.json"))  # no run went on to finish
