"""``-optimize --storage postgresql://...`` on a real PostgreSQL server: two workers, one study.

The fixture starts a throw-away server (Debian's ``postgresql`` package, which
``tests/scripts/ensure_postgres.sh`` installs from ``make test``) as the ``postgres`` user, on a
free port of 127.0.0.1 with its data and socket in a temporary folder, with a database and a
user that logs in with a password (so the redaction of that password is tested too). The test
skips only where no server is installed, and never in CI (``CI=true``): there it fails.
"""

from __future__ import annotations

import glob
import os
import pathlib
import pwd
import secrets
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator

import pytest
from extras import need
from zoo_helpers import TINY_ENV, call_main, cli_env

optuna = need("optuna", "tune")

ENSURE = "bash tests/scripts/ensure_postgres.sh"
K = 3  # trials per worker
# 200 steps, two evaluations, no pruner (every trial must complete): a few seconds a trial.
TUNE = ["train", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "-n", "200", "-optimize",
        "--n-evaluations", "2", "--pruner", "none", "--sampler", "random", *TINY_ENV,
        "-params", "learning_starts:50", "buffer_size:1000", "gradient_steps:1"]


def _unavailable(reason: str) -> None:
    """Skip with the reason, or fail in CI, where the server must be there."""
    if os.environ.get("CI", "").lower() in ("true", "1"):
        pytest.fail(f"{reason}: CI must run the PostgreSQL test ({ENSURE} installs the server)", pytrace=False)
    pytest.skip(f"{reason}; install it with: {ENSURE}")


def _bin_dir() -> pathlib.Path | None:
    """The newest server's binaries: Debian keeps them in /usr/lib/postgresql/<version>/bin."""
    found = glob.glob("/usr/lib/postgresql/*/bin/initdb")
    if found:
        newest = max(found, key=lambda p: [int(x) if x.isdigit() else 0 for x in pathlib.Path(p).parts[-3].split(".")])
        return pathlib.Path(newest).parent
    initdb = shutil.which("initdb")
    return pathlib.Path(initdb).parent if initdb else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url() -> Iterator[str]:
    """``postgresql://sb3br:<password>@127.0.0.1:<port>/sb3br`` of a server that lives for this module."""
    bin_dir = _bin_dir()
    if bin_dir is None:
        _unavailable("no PostgreSQL server (initdb) found under /usr/lib/postgresql/*/bin or on PATH")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        _unavailable("no psycopg 3 (pip install -e '.[postgres]')")
    as_server: list[str] = []
    owner = None
    if os.geteuid() == 0:  # the server refuses to run as root: it runs as the postgres user
        try:
            owner = pwd.getpwnam("postgres")
        except KeyError:
            _unavailable("running as root and there is no postgres user to run the server")
        as_server = ["runuser", "-u", "postgres", "--"] if shutil.which("runuser") else ["su", "postgres", "-s",
                                                                                          "/bin/sh", "-c"]
    base = pathlib.Path(tempfile.mkdtemp(prefix="sb3br-pg-", dir="/tmp"))  # short: the socket path has a limit
    data, log = base / "data", base / "server.log"
    if owner is not None:
        os.chown(base, owner.pw_uid, owner.pw_gid)

    def run(*cmd: str | os.PathLike) -> subprocess.CompletedProcess:
        args = [str(c) for c in cmd]
        # su takes one shell command line; runuser (util-linux) the arguments themselves.
        args = [*as_server, shlex.join(args)] if as_server[:1] == ["su"] else [*as_server, *args]
        # In the server's own folder: the tests' cwd may be closed to the postgres user (a clone under /root).
        return subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=base)

    password = "pw-" + secrets.token_hex(8)
    started = False
    try:
        done = run(bin_dir / "initdb", "-D", data, "-U", "postgres", "-E", "UTF8", "--locale=C", "--no-sync",
                   "--auth-local=trust", "--auth-host=scram-sha-256")
        assert done.returncode == 0, f"initdb failed: {done.stderr[-2000:]}"
        for _ in range(3):  # another process may take the free port before the server binds it
            port = _free_port()
            # A throw-away server: durability off, so that it starts and commits fast.
            options = (f"-p {port} -k {base} -c listen_addresses=127.0.0.1 -c fsync=off -c synchronous_commit=off "
                       "-c full_page_writes=off")
            started = True
            done = run(bin_dir / "pg_ctl", "-D", data, "-l", log, "-o", options, "-w", "-t", "60", "start")
            if done.returncode == 0 or "already in use" not in _tail(log):
                break
        assert done.returncode == 0, f"pg_ctl start failed: {done.stderr[-1000:]} {_tail(log)}"
        done = run(bin_dir / "psql", "-h", base, "-p", port, "-U", "postgres", "-d", "postgres", "-v", "ON_ERROR_STOP=1",
                   "-c", f"CREATE ROLE sb3br LOGIN PASSWORD '{password}'", "-c", "CREATE DATABASE sb3br OWNER sb3br")
        assert done.returncode == 0, f"creating the user and database failed: {done.stderr[-1000:]}"
        yield f"postgresql://sb3br:{password}@127.0.0.1:{port}/sb3br"
    finally:
        if started:
            run(bin_dir / "pg_ctl", "-D", data, "-m", "fast", "-w", "-t", "60", "stop")
        shutil.rmtree(base, ignore_errors=True)


def _tail(path: pathlib.Path) -> str:
    try:
        return path.read_text()[-1500:]
    except OSError:
        return ""


def _sb3_br() -> list[str]:
    """The installed console script, as a user runs it (``.venv/bin/sb3-br``)."""
    script = pathlib.Path(sys.executable).with_name("sb3-br")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "sb3_br.zoo"]


def test_two_workers_on_one_postgres_study_record_every_trial(postgres_url: str, tmp_path: pathlib.Path):
    password = postgres_url.split(":")[2].split("@")[0]
    workers = [
        subprocess.Popen([*_sb3_br(), *TUNE, "-f", f"logs_{i}", "--n-trials", str(K), "--seed", str(i),
                          "--storage", postgres_url, "--study-name", "s"],
                         cwd=tmp_path, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for i in range(2)
    ]  # fmt: skip
    outputs = []
    try:
        for proc in workers:
            out, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err
            outputs.append(out + err)
    finally:
        for proc in workers:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    # Read back with SQLAlchemy's psycopg 3 URL, independently of how the zoo opens it.
    storage = optuna.storages.RDBStorage(postgres_url.replace("postgresql://", "postgresql+psycopg://", 1))
    trials = optuna.load_study(study_name="s", storage=storage).trials
    assert len(trials) == 2 * K
    assert sorted(t.number for t in trials) == list(range(2 * K))
    assert [t.state.name for t in trials] == ["COMPLETE"] * (2 * K)
    assert all(t.value is not None and len(t.intermediate_values) == 2 for t in trials)
    # The storage is named in the output and in the best trial's file, but never its password.
    redacted = postgres_url.replace(password, "***")
    for output in outputs:
        assert redacted in output and password not in output
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert any(p.name.endswith("_best.yml") for p in written)
    assert all(password not in p.read_text(errors="replace") for p in written)


def test_a_wrong_password_is_one_line_without_the_password(postgres_url: str, tmp_path: pathlib.Path, capsys,
                                                           monkeypatch):
    monkeypatch.chdir(tmp_path)
    password = postgres_url.split(":")[2].split("@")[0]
    wrong = postgres_url.replace(password, "not-" + password)
    code, out, err = call_main([*TUNE, "-n", "40", "--n-trials", "1", "--storage", wrong, "--verbose", "0"], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("sb3-br train: error: cannot reach the database of storage")
    assert "password authentication failed" in err
    assert password not in err + out and "sb3br:***@127.0.0.1" in err
    assert not (tmp_path / "logs").exists()  # nothing written before the error
