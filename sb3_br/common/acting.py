"""The team's exploration actions for one joint step, every agent at once, with SB3's numbers.

:func:`~sb3_br.common.agent_view.sample_action` asks each agent's SB3 policy through its
``nn.Module`` tree: about ten module calls, a tensor conversion and a random-stream swap per agent
and step. On one world that Python overhead is most of a joint step (the forward itself is a few
microseconds). :class:`TeamActing` does the same for every agent whose actor is SB3's deterministic
``Actor`` (TD3's: a flattened observation through ``Linear``/activation layers; br-TD3, MADDPG,
ITD3): it reads each actor's layers once into a plan, converts the step's observations once (one
preallocated array per observation size, shared with torch), runs each plan with the very
functions the modules call (``F.linear``, ``th.relu`` as ``F.relu`` does, ``th.tanh``), and converts the outputs once.

The numbers are SB3's bit for bit: the same kernels on the same inputs, no draw from torch (a
deterministic actor draws nothing, so its stream is not swapped), and the warm-up and the action
noise from each agent's own numpy stream as before. Every other agent (SAC's stochastic actors,
gSDE, a policy of the user's own) acts through ``sample_action`` unchanged.

``batched=True`` (the team's ``acting="batched"``) runs the agents whose plans have the same layers
and sizes as one batched forward: per layer one ``baddbmm`` over their stacked weights, restacked
(in place, into buffers kept between steps) only when a parameter changed (its version counter, or
the tensor itself, as an optimizer step, ``load_state_dict`` or a replacement makes it). That is a
third of the kernel calls with three agents; the price is the last bit: a batched matmul sums in
another order than ``F.linear`` on some layer shapes, so the actions are SB3's to about 1e-7, not bit
for bit (deterministic all the same: the same seed gives the same run). A width group whose agents'
layers differ acts agent by agent as above.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn
from torch.nn import functional as F

from sb3_br.common.agent_view import sample_action
from sb3_br.common.noise import clip_unit, draw_noise

Layer = Callable[[th.Tensor], th.Tensor]
# What each elementwise module's forward calls (nn.ReLU.forward is F.relu(x, inplace=False)).
_ACTIVATIONS: dict[type[nn.Module], Layer] = {nn.ReLU: th.relu, nn.Tanh: th.tanh, nn.Identity: lambda x: x}


def _linear(layer: nn.Linear) -> Layer:
    # The parameters are read at each call: one replaced as a whole (not in place) is still seen.
    params = layer._parameters
    linear = lambda x: F.linear(x, params["weight"], params["bias"])  # noqa: E731
    linear.params = params  # type: ignore[attr-defined]  # what a batched forward stacks
    return linear


def _signature(plan: list[Layer]) -> tuple[object, ...] | None:
    """What must agree for plans to run as one batched forward: each layer's function, or a linear
    layer's weight shape; ``None`` for a layer without a bias (left to the per-agent path)."""
    parts: list[object] = []
    for layer in plan:
        params = getattr(layer, "params", None)
        if params is None:
            parts.append(layer)
        elif params["bias"] is None:
            return None
        else:
            parts.append(tuple(params["weight"].shape))
    return tuple(parts)


class _Stacked:
    """The linear layers of k plans of one signature, stacked: (k, out, in) weights and (k, 1, out)
    biases, kept between steps and written again only when a parameter changed."""

    def __init__(self, plans: list[list[Layer]]) -> None:
        k = len(plans)
        # Per linear layer, the k agents' parameter dicts (read at each step: a replaced tensor is seen).
        self._dicts = [[layer.params for layer in plan if hasattr(layer, "params")] for plan in plans]  # type: ignore[attr-defined]
        self._steps: list[Layer | None] = []  # the plan's layers: None for a linear one (batched below)
        self.weights: list[th.Tensor] = []
        self.biases: list[th.Tensor] = []
        for layer in plans[0]:
            params = getattr(layer, "params", None)
            if params is None:
                self._steps.append(layer)
                continue
            out_dim, in_dim = params["weight"].shape
            self.weights.append(th.empty(k, out_dim, in_dim))
            self.biases.append(th.empty(k, 1, out_dim))
            self._steps.append(None)
        self._weights_t = [w.transpose(1, 2) for w in self.weights]  # views: the in-place restack shows
        self._stamp: list[int] = []

    def _restack_if_changed(self) -> bool:
        """Stack again where a parameter was trained, loaded or replaced since the last step (its
        version counter, its storage or the tensor itself changed); False where a parameter no
        longer has the stack's shape (the caller builds another). In-place writes that bypass the
        version counter (``p.data.copy_(...)``) are not seen: write parameters through
        ``load_state_dict``/``set_parameters`` or an optimizer, or act with the exact path."""
        tensors = [t for dicts in self._dicts for d in dicts for t in (d["weight"], d["bias"])]
        stamp = [t._version for t in tensors]
        stamp += map(id, tensors)
        stamp += (t.data_ptr() for t in tensors)
        if stamp == self._stamp:
            return True
        for j, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            weights = [dicts[j]["weight"] for dicts in self._dicts]
            biases = [dicts[j]["bias"] for dicts in self._dicts]
            if any(w.shape != weight.shape[1:] for w in weights) or any(b is None or b.shape != bias.shape[2:]
                                                                          for b in biases):
                return False
            th.stack(weights, out=weight)
            th.stack([b.unsqueeze(0) for b in biases], out=bias)
        self._stamp = stamp
        return True

    def forward(self, x: th.Tensor) -> th.Tensor | None:
        """(k, B, in) observations -> (k, B, out) actions, one batched call per layer; ``None`` where
        the parameters no longer fit the stack."""
        if not self._restack_if_changed():
            return None
        h, j = x, 0
        for step in self._steps:
            if step is None:
                h = th.baddbmm(self.biases[j], h, self._weights_t[j])
                j += 1
            else:
                h = step(h)
        return h


def actor_plan(learner: OffPolicyAlgorithm) -> list[Layer] | None:
    """The layers of ``learner``'s actor as plain functions, or ``None`` where its actions are not
    SB3's deterministic MLP actor's (another ``_predict``, another extractor or layer, gSDE, a device
    other than the CPU: the team then asks the policy itself).

    The functions hold the layers and read their parameters at each call; :class:`Plans` checks a plan
    against its actor at every use and builds it again where the actor changed.
    """
    policy = getattr(learner, "policy", None)
    actor = getattr(policy, "actor", None)
    if (not isinstance(policy, TD3Policy) or type(policy)._predict is not TD3Policy._predict
            or type(actor) is not Actor or getattr(learner, "use_sde", False)):
        return None
    extractor = actor.features_extractor
    if type(extractor) is not FlattenExtractor or len(actor.observation_space.shape) != 1:
        return None
    if any(p.device.type != "cpu" for p in actor.parameters()) or type(actor.mu) is not nn.Sequential:
        return None
    plan: list[Layer] = []
    for layer in actor.mu:
        if type(layer) is nn.Linear:
            plan.append(_linear(layer))
        elif type(layer) in _ACTIVATIONS and not getattr(layer, "inplace", False):
            plan.append(_ACTIVATIONS[type(layer)])
        else:
            return None
    return plan


class _Entry:
    """One agent's cached plan and the objects it was read from."""

    __slots__ = ("actor", "first", "layers", "modules", "mu", "plan", "policy")

    def __init__(self, learner: OffPolicyAlgorithm) -> None:
        self.policy = learner.policy
        self.actor = getattr(self.policy, "actor", None)
        self.mu = getattr(self.actor, "mu", None)
        self.layers = tuple(self.mu._modules.values()) if isinstance(self.mu, nn.Module) else ()
        self.modules = (self.actor, self.mu, *self.layers)
        self.plan = actor_plan(learner)
        # The first linear layer and its function: a deep copy of the team copies the layer, not the
        # function, whose parameters are then the original's.
        self.first = next(((fn, layer) for fn, layer in zip(self.plan or [], self.layers) if hasattr(fn, "params")),
                          None)

    def fits(self, policy: object) -> bool:
        """Whether the plan was read from ``policy``'s actor as it is now (submodules read from
        ``_modules``: ``nn.Module.__getattr__`` costs more than the rest of the check)."""
        if policy is not self.policy or self.mu is None:
            return policy is self.policy and getattr(policy, "actor", None) is self.actor
        return (policy._modules.get("actor") is self.actor  # type: ignore[attr-defined]
                and self.actor._modules.get("mu") is self.mu  # type: ignore[union-attr]
                and tuple(self.mu._modules.values()) == self.layers
                and (self.first is None or self.first[0].params is self.first[1]._parameters))  # type: ignore[attr-defined]

    def usable(self) -> bool:
        """Whether the plan answers for the policy now: no forward hook it would skip, no ``_predict``
        of the instance's own, parameters on the CPU."""
        if "_predict" in vars(self.policy):
            return False
        for module in self.modules:
            if module._forward_hooks or module._forward_pre_hooks:  # type: ignore[union-attr]
                return False
        return self.first is None or self.first[0].params["weight"].is_cpu  # type: ignore[attr-defined]


class Plans:
    """Each agent's :func:`actor_plan`, checked at every use against the actor it was read from.

    It is built again when the policy, the actor, its ``mu`` or one of its layers is another object
    (``load``, ``set_parameters`` of a whole policy, a layer replaced, a deep copy of the team: a
    copy's plan would still read the original's parameters); a forward hook, an instance's own
    ``_predict`` or parameters moved off the CPU send the agent back to its policy. Parameters
    written in place or replaced one by one are read by the plan at each call.
    """

    def __init__(self) -> None:
        self._cached: dict[str, _Entry] = {}

    def get(self, name: str, learner: OffPolicyAlgorithm) -> list[Layer] | None:
        """The plan of agent ``name``'s ``learner`` (``None``: it acts through its policy)."""
        entry = self._cached.get(name)
        if entry is None or not entry.fits(learner.policy):
            entry = self._cached[name] = _Entry(learner)
        return entry.plan if entry.plan is not None and entry.usable() else None


def run_plan(plan: list[Layer], batch: np.ndarray) -> np.ndarray:
    """A plan's actions for a (n, obs_dim) float32 batch: the actor's ``forward`` bit for bit (the same
    functions on the same input), without its module calls."""
    h = th.from_numpy(batch)
    with th.no_grad():
        for layer in plan:
            h = layer(h)
    return h.numpy()


# Bytes each agent's input starts on. A matrix product's rounding can depend on where its input lies:
# measured on an AMD EPYC (torch 2.13 CPU), a (3, 14) batch that started 8 bytes off a 16-byte boundary
# gave other last bits than the same numbers in an array of their own, which numpy aligns. Every row
# of the step's input starts on a 64-byte boundary, as an allocation of its own would on any CPU.
ALIGNMENT = 64


def _aligned_rows(k: int, n: int, width: int) -> np.ndarray:
    """A zeroed (k, n, width) float32 array whose k rows each start on an :data:`ALIGNMENT`-byte boundary
    (rows padded to a whole number of boundaries; each row itself contiguous)."""
    per = ALIGNMENT // 4  # float32s per boundary
    row = n * width
    stride = -(-row // per) * per
    raw = np.zeros(k * stride + per, dtype=np.float32)
    start = (-raw.ctypes.data % ALIGNMENT) // 4
    return raw[start : start + k * stride].reshape(k, stride)[:, :row].reshape(k, n, width)


class TeamActing:
    """Exploration actions of every agent for one joint step (what ``learn()`` steps the worlds with).

    :param agent_names: the team's agents, agent order
    :param n_envs: worlds B
    :param batched: one batched forward per group of agents with the same layers (to about 1e-7 of
        SB3's numbers, see the module's docstring); ``False``: SB3's numbers bit for bit
    """

    def __init__(self, agent_names: Sequence[str], n_envs: int, batched: bool = False) -> None:
        self.agent_names = list(agent_names)
        self.n_envs = n_envs
        self.batched = batched
        self._stacked: dict[int, tuple[list[int], _Stacked | None]] = {}  # width -> (its plans' ids, their stack)
        self._plans = Plans()
        # observation width -> (a (k, B, width) array torch shares, its k rows as tensors, the agents of the
        # rows, the whole array as one tensor)
        self._inputs: dict[int, tuple[np.ndarray, list[th.Tensor], list[str], th.Tensor]] = {}

    def _plan(self, name: str, learner: OffPolicyAlgorithm) -> list[Layer] | None:
        return self._plans.get(name, learner)

    def _input(self, width: int, names: list[str]) -> tuple[np.ndarray, list[th.Tensor], th.Tensor]:
        """The preallocated input of the agents ``names`` (observations of ``width``): an array and, sharing
        its memory, one tensor per agent and one of them all (made once: torch's indexing costs more than
        the copy)."""
        cached = self._inputs.get(width)
        if cached is None or cached[2] != names:
            array = _aligned_rows(len(names), self.n_envs, width)
            tensor = th.from_numpy(array)
            cached = (array, [tensor[k] for k in range(len(names))], list(names), tensor)
            self._inputs[width] = cached
        return cached[0], cached[1], cached[3]

    def _stack(self, width: int, plans: list[list[Layer]]) -> _Stacked | None:
        """The stack of ``plans`` (the agents of one observation width), or ``None`` where they are
        one agent or their layers differ; made again when a plan is new."""
        ids = [id(plan) for plan in plans]
        cached = self._stacked.get(width)
        if cached is None or cached[0] != ids:
            signatures = {_signature(plan) for plan in plans}
            ok = len(plans) > 1 and len(signatures) == 1 and None not in signatures
            cached = (ids, _Stacked(plans) if ok else None)
            self._stacked[width] = cached
        return cached[1]

    def actions(self, learners: Mapping[str, OffPolicyAlgorithm], obs: Mapping[str, np.ndarray],
                active: np.ndarray) -> dict[str, np.ndarray]:
        """Agent -> (B, d) normalized action, the numbers :func:`sample_action` gives each agent.

        :param obs: agent -> (B, obs_dim) float32 observation
        :param active: (B, N) the agents in their world's episode
        """
        everyone = bool(active.all())
        fast: dict[int, list[tuple[str, list[Layer]]]] = {}  # observation width -> agents with a plan
        for i, name in enumerate(self.agent_names):
            learner = learners[name]
            if learner.num_timesteps < learner.learning_starts or not (everyone or active[:, i].any()):
                continue
            plan = self._plan(name, learner)
            o = obs[name]
            if plan is not None and o.dtype == np.float32 and o.ndim == 2 and o.shape[0] == self.n_envs:
                fast.setdefault(o.shape[1], []).append((name, plan))
        outputs: list[th.Tensor] = []
        order: list[str] = []
        acted: dict[str, np.ndarray] = {}
        if fast:
            with th.no_grad():
                for width, group in fast.items():
                    names = [name for name, _ in group]
                    array, inputs, whole = self._input(width, names)
                    for k, name in enumerate(names):  # the one copy of the step's observations torch reads
                        array[k] = obs[name]
                    stacked = self._stack(width, [plan for _, plan in group]) if self.batched else None
                    out = stacked.forward(whole) if stacked is not None else None
                    if out is not None:  # (k, B, d): its own conversion back, a row per agent
                        rows = out.numpy()
                        acted.update((name, rows[k]) for k, name in enumerate(names))
                        continue
                    if stacked is not None:  # a parameter of another shape: stacked anew next step
                        del self._stacked[width]
                    for h, (name, plan) in zip(inputs, group):
                        for layer in plan:
                            h = layer(h)
                        outputs.append(h)
                        order.append(name)
            if outputs:
                joint = th.cat(outputs, dim=1).numpy() if len(outputs) > 1 else outputs[0].numpy()  # one conversion back
        column = 0
        for name, out in zip(order, outputs):
            dim = out.shape[1]
            acted[name] = joint[:, column : column + dim]
            column += dim
        actions: dict[str, np.ndarray] = {}
        for i, name in enumerate(self.agent_names):
            learner = learners[name]
            action = acted.get(name)
            if action is None:
                actions[name] = sample_action(learner, obs[name], active[:, i])
            elif learner.action_noise is not None:
                noise = draw_noise(learner.action_noise, learner.team_rng)  # type: ignore[attr-defined]
                actions[name] = clip_unit(action + noise)  # a fresh array: clipped in place
            else:
                actions[name] = action.copy()  # the step's own array, as sample_action's
        return actions
