"""Fused (ensemble) twin critic vs SB3's separate-network ``ContinuousCritic``, and the fused vs
separate dyadic best response.

Prints, in one run, medians over repeats on one torch thread:

* one critic update (forward of both twins, sum of the twins' MSE, backward, Adam step) at
  batch 1,024, (64, 64) hidden layers, obs 14, joint action 6, for ``ContinuousCritic`` and
  ``EnsembleContinuousCritic``, and their ratio;
* one forward + backward of a 2-head dyadic best response (obs 14, own action 2, others 2 and 2)
  for ``BestResponse`` and ``EnsembleBestResponse``;
* with ``--variants``, the same critic update computed with other layouts of the fused maths
  (the choices behind ``EnsembleLinear.forward`` and ``EnsembleMLP``'s in-place ReLU).

The two models of each pair hold the same weights, and their numbers are checked equal first.
Each repeat times the models alternately, so load from other processes hits both alike; the CPU
time of this thread is printed beside the wall time because the machine may be shared.

Usage: ``python benchmarks/ensemble_critic.py [--repeats 15] [--steps 50] [--variants]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from sb3_br.common.br.policies import BestResponse
from sb3_br.common.ensemble import (
    EnsembleBestResponse,
    EnsembleContinuousCritic,
    EnsembleMLP,
    load_from_separate,
)

OBS_DIM, JOINT_ACT_DIM, OWN_ACT_DIM, OTHER_ACT_DIMS, BATCH, NET_ARCH = 14, 6, 2, (2, 2), 1024, [64, 64]


def time_alternately(
    fns: dict[str, Callable[[], object]], repeats: int, steps: int
) -> dict[str, tuple[float, float]]:
    """Median (wall, thread CPU) seconds per call of each function; every repeat runs each one
    ``steps`` times, in turn."""
    for fn in fns.values():  # warm-up: allocator, Adam state, MKL kernels
        for _ in range(5):
            fn()
    wall: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start, start_cpu = time.perf_counter(), time.thread_time()
            for _ in range(steps):
                fn()
            wall[name].append((time.perf_counter() - start) / steps)
            cpu[name].append((time.thread_time() - start_cpu) / steps)
    return {name: (statistics.median(wall[name]), statistics.median(cpu[name])) for name in fns}


def report(title: str, timed: dict[str, tuple[float, float]]) -> None:
    """One line per model: wall and CPU microseconds, and the first model's time over this one's."""
    print(title)
    base_wall, base_cpu = next(iter(timed.values()))
    for name, (wall, cpu) in timed.items():
        print(
            f"  {name:<52} wall {wall * 1e6:7.1f} us ({base_wall / wall:.2f}x)   "
            f"cpu {cpu * 1e6:7.1f} us ({base_cpu / cpu:.2f}x)"
        )


def critic_update(
    qs: Callable[[th.Tensor, th.Tensor], tuple[th.Tensor, ...]],
    optimizer: th.optim.Optimizer,
    obs: th.Tensor,
    actions: th.Tensor,
    target: th.Tensor,
) -> Callable[[], None]:
    """One TD3 / SAC critic step: both twins, sum of their MSE to a fixed target, backward, Adam."""

    def step() -> None:
        loss = sum(F.mse_loss(q, target) for q in qs(obs, actions))
        optimizer.zero_grad()
        loss.backward()  # type: ignore[union-attr]
        optimizer.step()

    return step


def variant_forward(mlp: EnsembleMLP, first: str, add: str, inplace: bool) -> Callable[[th.Tensor], th.Tensor]:
    """The ensemble MLP's forward computed another way (same maths), for the layout comparison.

    :param first: ``"baddbmm"`` (stride-0 expanded input), ``"mm"`` (one addmm on the members'
        weights concatenated to (in, n*out), then a transposed view) or ``"mm_contiguous"`` (the same,
        copied to (n, batch, out))
    :param add: ``"baddbmm"`` (fused bias) or ``"bmm_add_"`` (bmm, then the bias added in place)
    :param inplace: ReLU in place (as ``EnsembleMLP``) or into a new tensor (as ``create_mlp``)
    """
    linears, act = mlp.linears, nn.ReLU(inplace=inplace)

    def layer(lin: nn.Module, x: th.Tensor) -> th.Tensor:
        if add == "baddbmm":
            return th.baddbmm(lin.bias, x, lin.weight)
        return th.bmm(x, lin.weight).add_(lin.bias)

    def forward(x: th.Tensor) -> th.Tensor:
        first_lin, n = linears[0], mlp.n
        if first == "baddbmm":
            y = layer(first_lin, x.unsqueeze(0).expand(n, -1, -1))
        else:
            w = first_lin.weight.permute(1, 0, 2).reshape(first_lin.in_features, -1)
            y = th.addmm(first_lin.bias.reshape(1, -1), x, w).view(x.shape[0], n, -1).transpose(0, 1)
            if first == "mm_contiguous":
                y = y.contiguous()
        for lin in linears[1:]:
            y = layer(lin, act(y))
        return y

    return forward


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--steps", type=int, default=50, help="calls per timed repeat")
    parser.add_argument("--variants", action="store_true", help="also time other layouts of the fused maths")
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(0)

    obs_space = spaces.Box(-1.0, 1.0, (OBS_DIM,))
    act_space = spaces.Box(-1.0, 1.0, (JOINT_ACT_DIM,))
    separate = ContinuousCritic(obs_space, act_space, NET_ARCH, FlattenExtractor(obs_space), OBS_DIM)
    fused = EnsembleContinuousCritic(obs_space, act_space, NET_ARCH, FlattenExtractor(obs_space), OBS_DIM)
    load_from_separate(fused, separate)
    obs, actions, target = th.randn(BATCH, OBS_DIM), th.rand(BATCH, JOINT_ACT_DIM) * 2 - 1, th.randn(BATCH, 1)
    for a, b in zip(separate(obs, actions), fused(obs, actions)):
        th.testing.assert_close(a, b, atol=1e-6, rtol=0)

    updates = {
        "ContinuousCritic (SB3)": critic_update(separate, th.optim.Adam(separate.parameters()), obs, actions, target),
        "EnsembleContinuousCritic": critic_update(fused, th.optim.Adam(fused.parameters()), obs, actions, target),
    }
    if args.variants:
        x = th.cat([obs, actions], dim=1)
        choices = [("baddbmm", "baddbmm", True), ("baddbmm", "baddbmm", False), ("baddbmm", "bmm_add_", False)]
        choices += [("mm", "baddbmm", False), ("mm", "bmm_add_", False), ("mm_contiguous", "baddbmm", False)]
        for first, add, inplace in choices:
            twin = EnsembleContinuousCritic(obs_space, act_space, NET_ARCH, FlattenExtractor(obs_space), OBS_DIM)
            fwd = variant_forward(twin.qf, first, add, inplace)
            th.testing.assert_close(fwd(x), twin.qf(x), atol=1e-6, rtol=0)
            relu = "relu_" if inplace else "relu"
            updates[f"  first layer {first}, bias {add}, {relu}"] = critic_update(
                lambda o, a, fwd=fwd: fwd(th.cat([o, a], dim=1)).unbind(0),
                th.optim.Adam(twin.parameters()),
                obs,
                actions,
                target,
            )
    timed = time_alternately(updates, args.repeats, args.steps)

    br_sep = BestResponse(OBS_DIM, OWN_ACT_DIM, list(OTHER_ACT_DIMS), "dyadic", NET_ARCH)
    br_fused = EnsembleBestResponse(OBS_DIM, OWN_ACT_DIM, list(OTHER_ACT_DIMS), NET_ARCH)
    load_from_separate(br_fused, br_sep)
    own, others = th.rand(BATCH, OWN_ACT_DIM) * 2 - 1, th.rand(BATCH, sum(OTHER_ACT_DIMS)) * 2 - 1
    th.testing.assert_close(br_sep(obs, own), br_fused(obs, own), atol=1e-6, rtol=0)

    def br_pass(model: nn.Module) -> Callable[[], None]:
        def run() -> None:
            model.zero_grad()
            F.mse_loss(model(obs, own), others).backward()

        return run

    br_timed = time_alternately(
        {"BestResponse (dyadic)": br_pass(br_sep), "EnsembleBestResponse": br_pass(br_fused)}, args.repeats, args.steps
    )

    print(
        f"torch {th.__version__}, {th.get_num_threads()} thread, batch {BATCH}, net_arch {tuple(NET_ARCH)}, "
        f"medians of {args.repeats} x {args.steps} calls; (separate / this) in brackets"
    )
    report(
        f"Twin critic update (obs {OBS_DIM}, joint action {JOINT_ACT_DIM}: forward, MSE, backward, Adam step)",
        timed,
    )
    report(
        f"Best response, {len(OTHER_ACT_DIMS)} heads (obs {OBS_DIM}, own action {OWN_ACT_DIM}, "
        f"others {OTHER_ACT_DIMS}: forward, MSE, backward)",
        br_timed,
    )


if __name__ == "__main__":
    main()
