"""Damaged insides of a valid team zip (a learner's SB3 zip with a cut-off ``policy.pth``, a ``data``
that is not JSON): one line naming the team file, the member and the agent, through the API and
through ``sb3-br enjoy --load-checkpoint``."""

from __future__ import annotations

import io
import pathlib
import zipfile
from collections.abc import Callable

import pytest
from team_helpers import TINY, make_env
from zoo_helpers import call_main

from sb3_br import BRTD3

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _rewrite(data: bytes, change: dict[str, Callable[[bytes], bytes]]) -> bytes:
    """``data`` (a zip) with the named members passed through ``change``."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            content = src.read(name)
            dst.writestr(name, change[name](content) if name in change else content)
    return out.getvalue()


def _in_agent(agent: str, member: str, damage: Callable[[bytes], bytes]) -> Callable[[bytes], bytes]:
    """A change of the team zip: ``member`` of ``agents/{agent}.zip`` passed through ``damage``."""
    return lambda team: _rewrite(team, {f"agents/{agent}.zip": lambda inner: _rewrite(inner, {member: damage})})


CASES = {
    "truncated policy.pth": ("agent_0", "policy.pth", lambda b: b[: len(b) // 2]),
    "data not JSON": ("agent_1", "data", lambda b: b"{not json"),
    "optimizer not a torch file": ("agent_0", "actor.optimizer.pth", lambda b: b"xx"),
    "empty pytorch_variables.pth": ("agent_1", "pytorch_variables.pth", lambda b: b""),
}


@pytest.fixture(scope="module")
def team_zip(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("team") / "team.zip"
    BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY).save(path)
    return path.read_bytes()


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_member_is_one_line_naming_the_file_the_member_and_the_agent(case: str, team_zip: bytes,
                                                                               tmp_path: pathlib.Path) -> None:
    agent, member, damage = CASES[case]
    path = tmp_path / "model.zip"
    path.write_bytes(_in_agent(agent, member, damage)(team_zip))
    with pytest.raises(ValueError) as info:
        BRTD3.load(path)
    message = str(info.value)
    assert "\n" not in message
    assert f"{path}: agents/{agent}.zip:{member} of agent {agent!r} is damaged" in message


def test_enjoy_of_a_damaged_checkpoint_is_one_line(team_zip: bytes, tmp_path: pathlib.Path,
                                                   capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = call_main(["train", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "-n", "20", "--seed", "0",
                              "--eval-freq", "-1", "--save-freq", "20", "--verbose", "0", "--env-kwargs", "n_agents:2",
                              "max_cycles:10", "-params", "learning_starts:10", "batch_size:8"], capsys)
    assert code == 0, err
    checkpoint = tmp_path / "logs" / "br_td3" / "CooperativeCollection-v0_1" / "rl_model_20_steps.zip"
    checkpoint.write_bytes(_in_agent("agent_0", "policy.pth", lambda b: b[:100])(checkpoint.read_bytes()))
    code, _, err = call_main(["enjoy", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "--load-checkpoint", "20",
                              "-n", "5"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert "rl_model_20_steps.zip: agents/agent_0.zip:policy.pth of agent 'agent_0' is damaged" in err
