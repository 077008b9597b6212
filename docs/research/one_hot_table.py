"""Probe (not in the product): is one component on one-hot states a table of Q-values?

The estimator of QIGMN's defaults (one component, ``missing_covariance="keep"``) on CliffWalking-v1's 48
one-hot cells learns fixed targets per (cell, action), uniform in [-100, 0], with noise of std 1, in 20
passes over the cells in random order. Three ways: one action's target per update (as Q-learning gives
them: the other Q entries missing), all four per update (nothing missing), and one per update with
``missing_covariance="impute"``. Prints the RMSE of the recalled Q-values against the targets, and the
share of cells whose best action is recalled, after 1, 5 and 20 passes (tuning.md, "One-hot states").

    python docs/research/one_hot_table.py
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

WAYS: list[tuple[str, dict[str, Any], bool]] = [
    ("one action per update (keep)", {}, False),
    ("all four actions per update (keep)", {}, True),
    ("one action per update (impute)", {"igmn_kwargs": {"missing_covariance": "impute"}}, False),
]


def one_update(cells: int, cell: int, targets: np.ndarray, action: int | None) -> np.ndarray:
    """The vector ``[one-hot state, Q_1..Q_4]``, shape (cells + 4,): one action's target (others NaN) or all."""
    x = np.full(cells + 4, np.nan)
    x[:cells] = 0.0
    x[cell] = 1.0
    if action is None:
        x[cells:] = targets
    else:
        x[cells + action] = targets[action]
    return x


def run(kwargs: dict[str, Any], joint: bool, passes: int = 20) -> list[str]:
    from sb3_qigmn import QIGMN

    model = QIGMN(gym.make("CliffWalking-v1"), prior=None, episode_control=None, seed=0, **kwargs)
    igmn, cells = model.igmn, 48
    rng = np.random.default_rng(0)
    truth = rng.uniform(-100.0, 0.0, size=(cells, 4))
    figures = []
    for k in range(1, passes + 1):
        for cell in rng.permutation(cells):
            noisy = truth[cell] + rng.normal(0.0, 1.0, 4)
            for action in [None] if joint else range(4):
                igmn.learn(one_update(cells, int(cell), noisy, action))
        if k in (1, 5, passes):
            q = np.array([igmn.recall(np.eye(cells)[c], cells) for c in range(cells)])
            rmse = float(np.sqrt(np.mean((q - truth) ** 2)))
            agree = float(np.mean(q.argmax(1) == truth.argmax(1)))
            figures.append(f"{k} passes: RMSE {rmse:.2f}, best action {agree:.2f}")
    return figures


def main() -> None:
    for label, kwargs, joint in WAYS:
        print(f"{label}: " + "; ".join(run(kwargs, joint)))


if __name__ == "__main__":
    main()
