"""Every learning algorithm as a composition, in one table: what its critics see, what its
agents act on while they collect experience, and whether it learns adversarially.

IMDDPG and MADDPG differ only in the critic's view; A2-MADDPG is MADDPG plus Algorithm 1's
state attack (while acting) and Eq 28–32's adversarial learning (in the critic target and the
actor loss). The ablations of each part, and the noise-injection control, are rows of the
same table: adding a variant touches nothing but :data:`VARIANTS`. This module imports no
torch, so configurations can be validated without it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

View = Literal["local", "joint"]
Acting = Literal["clean", "state_attack", "obs_noise"]


@dataclass(frozen=True)
class AlgoSpec:
    """One algorithm.

    ``view``: the critic's input — ``local`` (own observation and action, IMDDPG) or
    ``joint`` (every agent's, MADDPG). ``acting``: the observation an agent acts on while
    collecting experience — ``clean`` (its own), ``state_attack`` (Algorithm 1's lowest-Q'
    candidate among its observation and N_a noisy copies) or ``obs_noise`` (one noisy copy,
    the same noise scale σ_s, no adversarial choice). Transitions always store the true
    observation and evaluation always acts on it. ``adversarial``: Eq 28–32's perturbation of
    the other agents' actions in the critic target and the actor loss (needs a joint view).
    """

    view: View
    acting: Acting
    adversarial: bool
    label: str
    summary: str

    def __post_init__(self) -> None:
        if self.adversarial and self.view != "joint":
            raise ValueError(f"{self.label}: adversarial learning needs a joint critic")


VARIANTS: Mapping[str, AlgoSpec] = {
    "imddpg": AlgoSpec("local", "clean", False, "IMDDPG", "independent critics (own view)"),
    "maddpg": AlgoSpec("joint", "clean", False, "MADDPG", "centralised critics"),
    "a2maddpg": AlgoSpec(
        "joint", "state_attack", True, "A2-MADDPG", "MADDPG + state attack + adversarial learning"
    ),
    "a2maddpg-sa": AlgoSpec(
        "joint", "state_attack", False, "A2-MADDPG (state attack only)", "MADDPG + state attack"
    ),
    "a2maddpg-al": AlgoSpec(
        "joint", "clean", True, "A2-MADDPG (adversarial learning only)", "MADDPG + Eq 28–32"
    ),
    "maddpg-noise": AlgoSpec(
        "joint",
        "obs_noise",
        False,
        "MADDPG + observation noise",
        "MADDPG acting on s + N(0, σ_s²): the noise-injection control for the state attack",
    ),
}

#: Every algorithm name, in table order.
ALGOS: tuple[str, ...] = tuple(VARIANTS)
#: The three algorithms the paper compares (its tables' columns).
PAPER_ALGOS: tuple[str, ...] = ("imddpg", "maddpg", "a2maddpg")
#: The ablation of A2-MADDPG's two parts and the noise-injection control.
ABLATION_ALGOS: tuple[str, ...] = (
    "maddpg",
    "a2maddpg-sa",
    "a2maddpg-al",
    "maddpg-noise",
    "a2maddpg",
)
LABELS: Mapping[str, str] = {k: v.label for k, v in VARIANTS.items()}
