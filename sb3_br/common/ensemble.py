"""Fused ensembles of same-shape MLPs: the twin critics and the dyadic best-response heads.

SB3's ``ContinuousCritic`` runs its ``n_critics`` twins as separate ``nn.Sequential``s, one small
matmul per layer and twin. Here the members of an ensemble share one weight tensor per layer,
shaped ``(n, in, out)``, and a layer is one batched matmul (``torch.baddbmm``) for all of them.
The maths is unchanged: member k of :class:`EnsembleMLP` computes exactly what SB3's
``create_mlp`` network k computes with the same weights, and with the same seed it is initialised
with the very same numbers (the members are drawn one after another, layer by layer, with
``nn.Linear``'s own initialisation), so a fused and a separate model built from one seed start
equal. The helpers :func:`load_from_separate` / :func:`load_into_separate` copy weights between
the two layouts.

Used for the task critic ``Q_int(s_i, a)`` (Eq. 16) and native cost critic ``Q_nat(s_i, a_i)``
(Eq. 15) of br-TD3 / br-SAC, the centralized critics of MADDPG / MASAC, and the dyadic best
response ``π_br^j`` (Eq. 18); see ``docs/algorithms.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = [
    "EnsembleBestResponse",
    "EnsembleContinuousCritic",
    "EnsembleLinear",
    "EnsembleMLP",
    "load_from_separate",
    "load_into_separate",
    "member_sizes",
]


class EnsembleLinear(nn.Module):
    """``n`` affine maps ``x @ W_k + b_k`` of one shape, computed as one batched matmul.

    :param n: number of members
    :param in_features: input size of every member
    :param out_features: output size of every member
    :param device: where the parameters are created (as ``nn.Linear``'s factory argument)
    :param dtype: their dtype
    """

    def __init__(
        self,
        n: int,
        in_features: int,
        out_features: int,
        device: th.device | str | None = None,
        dtype: th.dtype | None = None,
    ) -> None:
        super().__init__()
        if n < 1 or in_features < 1 or out_features < 1:
            raise ValueError(
                f"EnsembleLinear needs n, in_features, out_features >= 1, got {n}, {in_features}, {out_features}."
            )
        self.n, self.in_features, self.out_features = n, in_features, out_features
        # (n, in, out): member k's matrix is the transpose of nn.Linear's (out, in) weight, the
        # layout ``baddbmm(bias, x, weight)`` reads without a transpose.
        self.weight = nn.Parameter(th.empty(n, in_features, out_features, device=device, dtype=dtype))
        self.bias = nn.Parameter(th.empty(n, 1, out_features, device=device, dtype=dtype))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Every member initialised as a fresh ``nn.Linear(in_features, out_features)``."""
        for k in range(self.n):
            self.reset_member(k)

    def reset_member(self, k: int, width: int | None = None) -> None:
        """Member k as a fresh ``nn.Linear(in_features, width)``, its columns past ``width`` zero.

        Draws from the global generator in ``nn.Linear.reset_parameters``'s order (weight with
        ``kaiming_uniform_(a=sqrt(5))`` on the ``(width, in)`` matrix, i.e. U(-1/sqrt(in), 1/sqrt(in)),
        then the bias with the same bound), so equal seeds give equal numbers.

        :param k: member index
        :param width: real output size of the member (default ``out_features``); the zero padding
            beyond it lets members of different output sizes share one tensor
        """
        width = self.out_features if width is None else width
        if not 1 <= width <= self.out_features:
            raise ValueError(f"Member {k}: width {width} must be in [1, {self.out_features}].")
        weight = th.empty(width, self.in_features, device=self.weight.device, dtype=self.weight.dtype)
        nn.init.kaiming_uniform_(weight, a=math.sqrt(5))
        bound = 1.0 / math.sqrt(self.in_features)
        bias = th.empty(width, device=self.bias.device, dtype=self.bias.dtype).uniform_(-bound, bound)
        with th.no_grad():
            self.weight[k].zero_()
            self.bias[k].zero_()
            self.weight[k, :, :width].copy_(weight.T)
            self.bias[k, 0, :width].copy_(bias)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """All members at once.

        :param x: ``(batch, in)``, the same input for every member, or ``(n, batch, in)``
        :return: ``(n, batch, out)``
        """
        if x.dim() == 2:
            # A stride-0 view, not a copy; measured faster than one mm on the concatenated
            # weights (whose (batch, n, out) result needs a transpose for the next layer).
            x = x.unsqueeze(0).expand(self.n, -1, -1)
        elif x.dim() != 3 or x.shape[0] != self.n:
            raise ValueError(f"EnsembleLinear input must be (batch, in) or ({self.n}, batch, in), got {tuple(x.shape)}.")
        return th.baddbmm(self.bias, x, self.weight)

    def forward_member(self, x: th.Tensor, k: int) -> th.Tensor:
        """Member k alone, ``(batch, in) -> (batch, out)``: one ``addmm`` on sliced weights."""
        return th.addmm(self.bias[k], x, self.weight[k])

    def extra_repr(self) -> str:
        return f"n={self.n}, in_features={self.in_features}, out_features={self.out_features}"


class EnsembleMLP(nn.Sequential):
    """``n`` MLPs of SB3's ``create_mlp`` shape as one network of :class:`EnsembleLinear` layers.

    ``forward`` maps ``(batch, in_dim)`` (or ``(n, batch, in_dim)``, one input per member) to
    ``(n, batch, max(out_dims))``; member k's output is the first ``out_dims[k]`` columns of slice
    k (:meth:`split`). Members of different output sizes share a last layer padded to the largest
    size with zero weights (their padded outputs are 0, or tanh(0) = 0, and get no gradient, so
    Adam leaves them at 0).

    :param n: number of members
    :param in_dim: input size of every member
    :param out_dim: output size of every member, or one size per member
    :param net_arch: hidden layer sizes, shared by the members
    :param activation_fn: hidden activation (parameter-free: one instance serves all members)
    :param squash_output: tanh on the output, as ``create_mlp(squash_output=True)``
    :param device: where the parameters are created
    :param dtype: their dtype
    """

    def __init__(
        self,
        n: int,
        in_dim: int,
        out_dim: int | Sequence[int],
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        squash_output: bool = False,
        device: th.device | str | None = None,
        dtype: th.dtype | None = None,
    ) -> None:
        out_dims = [int(out_dim)] * n if isinstance(out_dim, int) else [int(d) for d in out_dim]
        if len(out_dims) != n or min(out_dims, default=0) < 1:
            raise ValueError(f"EnsembleMLP needs {n} output sizes >= 1, got out_dim={out_dim}.")
        if any(True for _ in activation_fn().parameters()):
            raise ValueError(f"activation_fn {activation_fn.__name__} has parameters; an ensemble would share them.")
        sizes = [in_dim, *[int(h) for h in net_arch], max(out_dims)]
        # skip_init (built on the meta device, no draws): the draws happen below, member-major as
        # create_mlp's networks make them. skip_init needs a concrete device.
        device = th.get_default_device() if device is None else th.device(device)
        modules: list[nn.Module] = []
        for idx in range(len(sizes) - 1):
            modules.append(nn.utils.skip_init(EnsembleLinear, n, sizes[idx], sizes[idx + 1], device=device, dtype=dtype))
            if idx < len(sizes) - 2:
                # ReLU in place on the layer's fresh output (baddbmm's backward does not read its
                # output): same numbers, one buffer less per layer, measured 3-5% off an update.
                modules.append(nn.ReLU(inplace=True) if activation_fn is nn.ReLU else activation_fn())
        if squash_output:
            modules.append(nn.Tanh())
        super().__init__(*modules)
        self.n, self.in_dim, self.out_dims = n, in_dim, out_dims
        self.reset_parameters()

    def forward(self, x: th.Tensor) -> th.Tensor:
        """All members at once: ``(batch, in_dim)`` (or ``(n, batch, in_dim)``) to
        ``(n, batch, max(out_dims))``.

        ``nn.Sequential``'s loop, calling each layer's ``forward`` directly rather than through
        the module call machinery (hooks on the layers inside are not run): the same operations,
        about 13 us less per call, which is most of the cost of a forward at small batches.
        """
        for module in self:
            x = module.forward(x)
        return x

    @property
    def linears(self) -> list[EnsembleLinear]:
        """The layers with weights, input to output."""
        return [m for m in self if isinstance(m, EnsembleLinear)]

    def reset_parameters(self) -> None:
        """Member by member, layer by layer: the order in which separate ``create_mlp`` networks
        built one after another draw their weights, so a seed gives the same numbers as theirs."""
        linears = self.linears
        for k in range(self.n):
            for layer in linears[:-1]:
                layer.reset_member(k)
            linears[-1].reset_member(k, self.out_dims[k])

    def forward_member(self, x: th.Tensor, k: int) -> th.Tensor:
        """Member k alone, ``(batch, in_dim) -> (batch, out_dims[k])``, computing no other member."""
        for module in self:
            x = module.forward_member(x, k) if isinstance(module, EnsembleLinear) else module(x)
        return x[:, : self.out_dims[k]]

    def split(self, y: th.Tensor) -> tuple[th.Tensor, ...]:
        """The members' outputs ``(batch, out_dims[k])`` from ``forward``'s padded ``(n, batch, max)``."""
        return tuple(y[k, :, :d] for k, d in enumerate(self.out_dims))

    def load_members(self, networks: Sequence[nn.Module]) -> None:
        """Copy ``n`` separate ``create_mlp`` networks (``nn.Sequential``s) into the members, in place
        (the parameters stay the same objects, so optimizers built on them stay valid)."""
        pairs = self._member_pairs(networks)
        with th.no_grad():
            for k, member_layers in enumerate(pairs):
                for ens, lin in member_layers:
                    width = lin.out_features
                    ens.weight[k].zero_()
                    ens.bias[k].zero_()
                    ens.weight[k, :, :width].copy_(lin.weight.T)
                    ens.bias[k, 0, :width].copy_(lin.bias)

    def store_members(self, networks: Sequence[nn.Module]) -> None:
        """Copy the members into ``n`` separate ``create_mlp`` networks, in place (inverse of
        :meth:`load_members`)."""
        pairs = self._member_pairs(networks)
        with th.no_grad():
            for k, member_layers in enumerate(pairs):
                for ens, lin in member_layers:
                    width = lin.out_features
                    lin.weight.copy_(ens.weight[k, :, :width].T)
                    lin.bias.copy_(ens.bias[k, 0, :width])

    def _member_pairs(self, networks: Sequence[nn.Module]) -> list[list[tuple[EnsembleLinear, nn.Linear]]]:
        """Each member's (ensemble layer, separate layer) pairs, after checking the shapes match."""
        if len(networks) != self.n:
            raise ValueError(f"Expected {self.n} separate networks, got {len(networks)}.")
        linears = self.linears
        pairs = []
        for k, net in enumerate(networks):
            seps = [m for m in net.modules() if isinstance(m, nn.Linear)]
            if len(seps) != len(linears):
                raise ValueError(f"Member {k}: {len(seps)} linear layers, the ensemble has {len(linears)}.")
            for depth, (ens, lin) in enumerate(zip(linears, seps)):
                width = self.out_dims[k] if depth == len(linears) - 1 else ens.out_features
                if lin.bias is None or (lin.in_features, lin.out_features) != (ens.in_features, width):
                    raise ValueError(
                        f"Member {k}, layer {depth}: nn.Linear({lin.in_features}, {lin.out_features}, "
                        f"bias={lin.bias is not None}) does not match ({ens.in_features}, {width}, bias=True)."
                    )
            pairs.append(list(zip(linears, seps)))
        return pairs


class EnsembleContinuousCritic(BaseModel):
    """Drop-in for SB3's ``ContinuousCritic`` whose ``n_critics`` twins are one :class:`EnsembleMLP`.

    Same constructor, same ``forward`` (the tuple of ``(batch, 1)`` Q-values, one per twin),
    ``q1_forward`` (twin 0 alone) and features-extractor semantics, so SB3's TD3 / SAC train it
    unchanged. Only the parameter layout (``state_dict`` keys ``qf.<layer>.weight`` of shape
    ``(n_critics, in, out)``) differs; :func:`load_from_separate` converts.

    :param observation_space: observation space
    :param action_space: action space (its flat size is the action input)
    :param net_arch: hidden layer sizes of each twin
    :param features_extractor: network to extract features
    :param features_dim: number of features
    :param activation_fn: hidden activation
    :param normalize_images: divide image observations by 255
    :param n_critics: number of twins
    :param share_features_extractor: whether the extractor is shared with the actor (then the
        critic loss does not train it)
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        action_dim = get_action_dim(self.action_space)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.qf = EnsembleMLP(n_critics, features_dim + action_dim, 1, net_arch, activation_fn)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """Every twin's ``Q(s, a)``, a tuple of ``n_critics`` tensors of shape (batch, 1)."""
        # As ContinuousCritic: a shared extractor is trained by the actor loss only.
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return self.qf(th.cat([features, actions], dim=1)).unbind(0)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """Twin 0 alone (TD3's actor loss), computing no other twin; shape (batch, 1)."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.qf.forward_member(th.cat([features, actions], dim=1), 0)


class EnsembleBestResponse(nn.Module):
    """Dyadic best response ``π_br^j : (s_i, a_i) -> a_j`` for every j != i (Eq. 18) as one ensemble.

    Same function as ``BestResponse(mode="dyadic")``: input ``cat(s_i.flatten(1), a_i)``, one
    tanh-squashed MLP per other agent, outputs concatenated in agent order. The heads may have
    different output sizes ``d_j``. The nature model (Eq. 17) is the one-head case
    ``other_action_dims=[sum_j d_j]``.

    :param obs_dim: flat size of the agent's observation
    :param own_action_dim: size of ``a_i``
    :param other_action_dims: sizes of ``a_j`` for j != i, in agent order
    :param net_arch: hidden layer sizes of each head
    :param activation_fn: hidden activation
    """

    def __init__(
        self,
        obs_dim: int,
        own_action_dim: int,
        other_action_dims: Sequence[int],
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        if not other_action_dims:
            raise ValueError("A best-response model needs at least one other agent (n_agents >= 2).")
        dims = [int(d) for d in other_action_dims]
        self.heads = EnsembleMLP(len(dims), obs_dim + own_action_dim, dims, net_arch, activation_fn, squash_output=True)

    def forward(self, obs: th.Tensor, own_action: th.Tensor) -> th.Tensor:
        """Predicted ``a_-i``, shape (batch, sum_{j != i} d_j), agent order."""
        y = self.heads(th.cat([obs.flatten(1), own_action], dim=1))
        if len(set(self.heads.out_dims)) == 1:
            # Equal sizes: (n, batch, d) -> (batch, n * d) is a single copy.
            return y.transpose(0, 1).reshape(y.shape[1], -1)
        return th.cat(self.heads.split(y), dim=1)


def _pair(ensemble: nn.Module, separate: nn.Module) -> tuple[EnsembleMLP, list[nn.Module]]:
    """The ensemble's MLP and the separate networks it corresponds to."""
    if isinstance(ensemble, EnsembleContinuousCritic) and isinstance(separate, ContinuousCritic):
        return ensemble.qf, list(separate.q_networks)
    if isinstance(ensemble, EnsembleBestResponse) and isinstance(getattr(separate, "heads", None), nn.ModuleList):
        return ensemble.heads, list(separate.heads)  # type: ignore[union-attr]
    raise ValueError(
        f"Cannot pair {type(ensemble).__name__} with {type(separate).__name__}: expected "
        "(EnsembleContinuousCritic, ContinuousCritic) or (EnsembleBestResponse, BestResponse)."
    )


def load_from_separate(ensemble: EnsembleContinuousCritic | EnsembleBestResponse, separate: nn.Module) -> None:
    """Put the weights of a ``ContinuousCritic`` (or ``BestResponse``) into its ensemble, in place.

    A critic's features extractor is copied too (it is part of the critic's ``state_dict``).

    :param ensemble: the fused model, overwritten
    :param separate: the separate-network model it copies
    """
    mlp, networks = _pair(ensemble, separate)
    mlp.load_members(networks)
    if isinstance(ensemble, EnsembleContinuousCritic):
        ensemble.features_extractor.load_state_dict(separate.features_extractor.state_dict())  # type: ignore[union-attr]


def load_into_separate(separate: nn.Module, ensemble: EnsembleContinuousCritic | EnsembleBestResponse) -> None:
    """Put the weights of an ensemble into a ``ContinuousCritic`` (or ``BestResponse``), in place
    (inverse of :func:`load_from_separate`).

    :param separate: the separate-network model, overwritten
    :param ensemble: the fused model it copies
    """
    mlp, networks = _pair(ensemble, separate)
    mlp.store_members(networks)
    if isinstance(ensemble, EnsembleContinuousCritic):
        separate.features_extractor.load_state_dict(ensemble.features_extractor.state_dict())  # type: ignore[union-attr]


def member_sizes(model: nn.Module) -> list[tuple[int, int]]:
    """``(input size, output size)`` of each member network of a twin critic or a best response,
    fused or separate (``EnsembleContinuousCritic`` / ``ContinuousCritic``, ``EnsembleBestResponse``
    / ``BestResponse``), in member order: what a test reads to check a model's shape on either path.

    :param model: the critic or best response
    """
    if isinstance(model, EnsembleContinuousCritic):
        return [(model.qf.in_dim, d) for d in model.qf.out_dims]
    if isinstance(model, EnsembleBestResponse):
        return [(model.heads.in_dim, d) for d in model.heads.out_dims]
    networks = model.q_networks if isinstance(model, ContinuousCritic) else getattr(model, "heads", None)
    if not isinstance(networks, (list, nn.ModuleList)):
        raise ValueError(f"{type(model).__name__} is neither a twin critic nor a best response.")
    sizes = []
    for net in networks:
        linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
        sizes.append((linears[0].in_features, linears[-1].out_features))
    return sizes
