"""sb3-qigmn: Q-learning with an Incremental Gaussian Mixture Network, as a Stable-Baselines3 algorithm."""

from sb3_qigmn.igmn import IGMN
from sb3_qigmn.planning import GridPlanner

__version__ = "0.1.0"

# The estimator is importable without torch / SB3 / gymnasium; the RL layer loads on first use.
_LAZY = {
    "QIGMN": "sb3_qigmn.qigmn",
    "IGMNPolicy": "sb3_qigmn.policies",
    "IGMNPlanner": "sb3_qigmn.planner",
    "PlannerPolicy": "sb3_qigmn.planner",
    "EpisodeControl": "sb3_qigmn.episode_control",
    "RandomPrior": "sb3_qigmn.episode_control",
    "LIFOReplayBuffer": "sb3_qigmn.buffers",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_qigmn' has no attribute {name!r}")


__all__ = [
    "IGMN",
    "EpisodeControl",
    "GridPlanner",
    "IGMNPlanner",
    "IGMNPolicy",
    "LIFOReplayBuffer",
    "PlannerPolicy",
    "QIGMN",
    "RandomPrior",
]
