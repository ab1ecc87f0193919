"""Which update round can compute which network — torch-free, so that a configuration is
checked (``learner.round = "fused"`` with a network it cannot compute is refused) without
importing torch.
"""

from __future__ import annotations

from typing import Any

#: What the written-out round (:mod:`pursuit.algos.fused`) assumes, as (learner option,
#: requirement, test). Its docstring lists the same, one per line.
FUSED_ASSUMPTIONS: tuple[tuple[str, str, Any], ...] = (
    ("activation", 'ReLU hidden layers (activation = "relu")', lambda lc: lc.activation == "relu"),
    ("layer_norm", "no LayerNorm (layer_norm = false)", lambda lc: not lc.layer_norm),
    (
        "actor_hidden",
        "at least one hidden layer in the actor and in the critic",
        lambda lc: len(lc.actor_hidden) > 0 and len(lc.critic_hidden) > 0,
    ),
)


def choose_round(learner: Any) -> tuple[str, str]:
    """(round, why) for a :class:`pursuit.config.run.LearnerConfig`.

    ``fused`` exactly when every :data:`FUSED_ASSUMPTIONS` holds under ``round = "auto"``;
    ``round = "fused"`` with an assumption broken raises a ConfigError naming the option.
    """
    from pursuit.errors import ConfigError

    broken = [(opt, need) for opt, need, ok in FUSED_ASSUMPTIONS if not ok(learner)]
    if learner.round == "autograd":
        return "autograd", "learner.round = autograd"
    if learner.round == "fused":
        if broken:
            opt, need = broken[0]
            raise ConfigError(
                "learner.round",
                f'"fused" cannot compute learner.{opt} = {getattr(learner, opt)!r}: the '
                f'written-out round assumes {need}; use round = "autograd" or "auto"',
            )
        return "fused", "learner.round = fused"
    if broken:
        return "autograd", "auto: the written-out round assumes " + "; ".join(
            need for _, need in broken
        )
    return "fused", "auto: the networks are the written-out round's (ReLU, no LayerNorm)"
