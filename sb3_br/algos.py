"""Every team algorithm by its rl-zoo name (``--algo``)."""

from __future__ import annotations

from sb3_br.br_sac import BRSAC
from sb3_br.br_td3 import BRTD3
from sb3_br.common.team import TeamAlgorithm
from sb3_br.independent import ISAC, ITD3
from sb3_br.maddpg import MADDPG
from sb3_br.masac import MASAC

ALGOS: dict[str, type[TeamAlgorithm]] = {
    "br_td3": BRTD3,
    "br_sac": BRSAC,
    "maddpg": MADDPG,
    "masac": MASAC,
    "itd3": ITD3,
    "isac": ISAC,
}


def get_algo(name: str) -> type[TeamAlgorithm]:
    """The team class registered as ``name``; an unknown name lists the known ones."""
    try:
        return ALGOS[name]
    except KeyError:
        raise ValueError(f"Unknown algorithm {name!r}; known algorithms: {sorted(ALGOS)}.") from None
