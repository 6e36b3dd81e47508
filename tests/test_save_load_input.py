"""Files that are not a team: one line saying what they are; atomic saves: umask and stale tmps."""

from __future__ import annotations

import io
import os
import pathlib
import stat
import subprocess
import sys
import zipfile

import gymnasium as gym
import pytest
from stable_baselines3 import TD3
from team_helpers import TINY, make_env

from sb3_br import BRSAC, BRTD3
from sb3_br.common.utils import _HOST, STALE_TMP_AGE_S, atomic_write

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def team_zip(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The bytes of a small br-TD3 team's save."""
    path = tmp_path_factory.mktemp("team") / "team.zip"
    BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY).save(path)
    return path.read_bytes()


def _rewrite(data: bytes, change: dict[str, bytes | None]) -> bytes:
    """``data`` (a zip) with members replaced (bytes) or removed (None)."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            if name not in change:
                dst.writestr(name, src.read(name))
            elif change[name] is not None:
                dst.writestr(name, change[name])
    return out.getvalue()


def _sb3_zip() -> bytes:
    buf = io.BytesIO()
    TD3("MlpPolicy", gym.make("Pendulum-v1"), buffer_size=10, learning_starts=1).save(buf)
    return buf.getvalue()


def _foreign_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("notes.txt", "hello")
    return buf.getvalue()


def _damaged(data: bytes) -> bytes:
    """``data`` with one byte of team.pkl's stored bytes flipped: the CRC no longer matches."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        info = zf.getinfo("team.pkl")
    # The member's data follows its local header (30 bytes, its name and an extra field).
    header = data[info.header_offset : info.header_offset + 30]
    start = info.header_offset + 30 + int.from_bytes(header[26:28], "little") + int.from_bytes(header[28:30], "little")
    middle = start + info.compress_size // 2
    return data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :]


CASES = {
    "truncated": (lambda team: team[: len(team) // 2], r"is not a zip file \(\d+ bytes: truncated"),
    "empty": (lambda team: b"", r"is not a zip file \(0 bytes"),
    "text": (lambda team: b"not a model\n", r"is not a zip file .*expected a team saved by TeamAlgorithm.save"),
    "plain SB3": (lambda team: _sb3_zip(), r"is a single-agent Stable-Baselines3 2\.\d+\.\d+ model \(load it with its SB3 "
                                            r"class, e\.g\. stable_baselines3\.TD3\.load\), not a team saved by"),
    "foreign zip": (lambda team: _foreign_zip(), r"is a zip of 1 file\(s\) \(notes\.txt\), not a team saved by"),
    "no team.pkl": (lambda team: _rewrite(team, {"team.pkl": None}), r"incomplete team file: team\.pkl missing"),
    "no agent": (lambda team: _rewrite(team, {"agents/agent_1.zip": None}), r"agents/agent_1\.zip missing"),
    "bad json": (lambda team: _rewrite(team, {"team.json": b"{"}), r"team\.json of .* is not valid JSON"),
    "json list": (lambda team: _rewrite(team, {"team.json": b"[]"}), r"team\.json of .* lacks 'class' and 'agents'"),
    "newer format": (lambda team: _rewrite(team, {"team.json": b'{"class": "BRTD3", "agents": [], "format_version": 9}'}),
                     r"team format version 9; this sb3-br reads versions up to 1"),
    "bad pickle": (lambda team: _rewrite(team, {"team.pkl": b"\x80\x05junk"}), r"team\.pkl of .* cannot be restored"),
    "bad agent zip": (lambda team: _rewrite(team, {"agents/agent_0.zip": b"x"}), r"agents/agent_0\.zip in .* is not a zip"),
    "damaged member": (_damaged, r"is damaged: team\.pkl cannot be read \("),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_a_file_that_is_not_a_team_is_one_line_saying_what_it_is(case: str, team_zip: bytes,
                                                                 tmp_path: pathlib.Path) -> None:  # fmt: skip
    make, pattern = CASES[case]
    path = tmp_path / "model.zip"
    path.write_bytes(make(team_zip))
    with pytest.raises(ValueError, match=pattern) as info:
        BRTD3.load(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_a_team_of_another_class_still_names_the_class(team_zip: bytes, tmp_path: pathlib.Path) -> None:
    (tmp_path / "m.zip").write_bytes(team_zip)
    with pytest.raises(ValueError, match=r"holds a BRTD3 team; load it with BRTD3\.load, not BRSAC"):
        BRSAC.load(tmp_path / "m.zip")
    assert BRTD3.load(tmp_path / "m.zip").agent_names == ["agent_0", "agent_1"]


def test_a_directory_or_nothing_is_named(tmp_path: pathlib.Path) -> None:
    (tmp_path / "model.zip").mkdir()
    with pytest.raises(ValueError, match=r"model\.zip is a directory, not a team saved by"):
        BRTD3.load(tmp_path / "model.zip")
    with pytest.raises(FileNotFoundError, match="No saved team at"):
        BRTD3.load(tmp_path / "nothing")


def test_a_file_that_is_not_a_buffer_file_is_named(team_zip: bytes, tmp_path: pathlib.Path) -> None:
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY)
    for data, pattern in [(team_zip[:100], r"is not a zip file"),
                          (team_zip, r"is a zip of 4 file\(s\) \(team\.json, .*\), not replay buffers saved by"),
                          (_sb3_zip(), r"is a single-agent Stable-Baselines3")]:  # fmt: skip
        (tmp_path / "buffers.pkl").write_bytes(data)
        with pytest.raises(ValueError, match=pattern) as info:
            model.load_replay_buffer(tmp_path / "buffers.pkl")
        assert "\n" not in str(info.value)
    with pytest.raises(FileNotFoundError, match="No saved replay buffers at"):
        model.load_replay_buffer(tmp_path / "none.pkl")


# --------------------------------------------------------------------------- atomic_write
def _write_hello(path: pathlib.Path) -> pathlib.Path:
    return atomic_write(path, lambda f: f.write(b"hello"))


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_write_respects_the_umask_as_open_does(umask: int, tmp_path: pathlib.Path) -> None:
    old = os.umask(umask)
    try:
        out = _write_hello(tmp_path / "a.bin")
        with open(tmp_path / "b.bin", "wb") as f:  # what SB3's save does
            f.write(b"hello")
    finally:
        os.umask(old)
    mode = stat.S_IMODE(out.stat().st_mode)
    assert mode == 0o666 & ~umask == stat.S_IMODE((tmp_path / "b.bin").stat().st_mode)
    assert out.read_bytes() == b"hello"


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_atomic_write_removes_the_tmps_of_killed_writers_only(tmp_path: pathlib.Path) -> None:
    target = tmp_path / "m.zip"
    dead = tmp_path / f".m.zip.{_HOST}-{_dead_pid()}-0123abcd.tmp"  # a writer killed mid-save
    alive = tmp_path / f".m.zip.{_HOST}-{os.getpid()}-89abcdef.tmp"  # a concurrent writer: this process
    remote = tmp_path / ".m.zip.otherhost-1-00000000.tmp"  # another machine's writer, recent
    old_remote = tmp_path / ".m.zip.otherhost-2-00000001.tmp"  # ... and one from two days ago
    legacy_old = tmp_path / ".m.zip.k2j_9xq1.tmp"  # an older sb3-br's mkstemp name, two days old
    legacy_new = tmp_path / ".m.zip.a8b7c6d5.tmp"  # the same, recent: its writer may still run
    other_target = tmp_path / f".m.zip.bak.{_HOST}-{_dead_pid()}-0123abcd.tmp"  # another file's, writer killed
    other_alive = tmp_path / f".n.zip.{_HOST}-{os.getpid()}-0123abcd.tmp"  # another file's, writer running
    for p in (dead, alive, remote, old_remote, legacy_old, legacy_new, other_target, other_alive):
        p.write_bytes(b"partial")
    two_days_ago = os.stat(remote).st_mtime - 2 * STALE_TMP_AGE_S
    for p in (old_remote, legacy_old):
        os.utime(p, (two_days_ago, two_days_ago))
    _write_hello(target)
    left = sorted(p.name for p in tmp_path.iterdir())
    # A killed writer's tmp goes whatever its target (the next checkpoint has another name than the killed one).
    assert left == sorted(p.name for p in (target, alive, remote, legacy_new, other_alive))


def test_a_killed_save_leaves_a_tmp_that_the_next_save_removes(tmp_path: pathlib.Path) -> None:
    target = tmp_path / "m.bin"
    code = (
        "import os, sys\n"
        "from sb3_br.common.utils import atomic_write\n"
        "def write(f):\n"
        "    f.write(b'partial'); f.flush(); os.kill(os.getpid(), 9)\n"
        f"atomic_write({str(target)!r}, write)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert proc.returncode == -9
    assert len(list(tmp_path.glob(".m.bin.*.tmp"))) == 1 and not target.exists()
    _write_hello(target)
    assert [p.name for p in tmp_path.iterdir()] == ["m.bin"] and target.read_bytes() == b"hello"
