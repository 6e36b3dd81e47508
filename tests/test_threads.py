"""``--threads`` sets the torch threads of a single run (the grids' workers use one each)."""

from __future__ import annotations

import torch as th
from zoo_helpers import TINY_ENV, TINY_PARAMS, call_main


def test_train_threads_flag_sets_torch_threads(tmp_path, capsys):
    before = th.get_num_threads()
    try:
        th.set_num_threads(2)
        code, _, err = call_main(["train", "--algo", "itd3", "--env", "CooperativeCollection-v0", "-f", str(tmp_path), "-n", "200", "--seed", "0",
                                  "--threads", "1", *TINY_ENV, *TINY_PARAMS], capsys)
        assert code == 0, err
        assert th.get_num_threads() == 1
    finally:
        th.set_num_threads(before)
