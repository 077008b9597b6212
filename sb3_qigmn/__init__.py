"""sb3-qigmn: Q-learning with an Incremental Gaussian Mixture Network, as a Stable-Baselines3 algorithm."""

from sb3_qigmn.igmn import IGMN
from sb3_qigmn.planning import GridPlanner

__version__ = "0.1.0"


def __getattr__(name: str):
    # The estimator is importable without torch / SB3 / gymnasium; the RL layer loads on first use.
    if name == "QIGMN":
        from sb3_qigmn.qigmn import QIGMN

        return QIGMN
    if name == "IGMNPolicy":
        from sb3_qigmn.policies import IGMNPolicy

        return IGMNPolicy
    if name == "LIFOReplayBuffer":
        from sb3_qigmn.buffers import LIFOReplayBuffer

        return LIFOReplayBuffer
    raise AttributeError(f"module 'sb3_qigmn' has no attribute {name!r}")


__all__ = ["IGMN", "GridPlanner", "IGMNPolicy", "LIFOReplayBuffer", "QIGMN"]
