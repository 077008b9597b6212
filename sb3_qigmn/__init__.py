"""sb3-qigmn: Q-learning with an Incremental Gaussian Mixture Network, as a Stable-Baselines3 algorithm."""

from sb3_qigmn.igmn import IGMN

__all__ = ["IGMN"]
__version__ = "0.1.0"
