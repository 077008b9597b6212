"""Probe (not in the product): is one component on one-hot states a table of Q-values?

The estimator of QIGMN's defaults (one component, ``missing_covariance="keep"``) on CliffWalking-v1's 48
one-hot cells learns fixed targets per (cell, action), uniform in [-100, 0], with noise of std 1, in 20
passes over the cells in random order. Three ways: one action's target per update (as Q-learning gives
them: the other Q entries missing), all four per update (nothing missing), and one per update with
``missing_covariance="impute"``. Prints the RMSE of the recalled Q-values against the targets, and the
share of cells whose best action is recalled, after 1, 5 and 20 passes; then each action's slope of the
recalled Q-values on the targets when 1, 2 or 4 actions are learned (tuning.md, "One-hot states").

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


def slopes(kwargs: dict[str, Any], n_actions: int, passes: int = 20) -> list[float]:
    """Per action, the slope of the recalled Q-values on the targets over the 48 cells, after ``passes``
    passes in which only the first ``n_actions`` actions are learned, one target per update."""
    from sb3_qigmn import QIGMN

    model = QIGMN(gym.make("CliffWalking-v1"), prior=None, episode_control=None, seed=0, **kwargs)
    igmn, cells = model.igmn, 48
    rng = np.random.default_rng(0)
    truth = rng.uniform(-100.0, 0.0, size=(cells, 4))
    for _ in range(passes):
        for cell in rng.permutation(cells):
            noisy = truth[cell] + rng.normal(0.0, 1.0, 4)
            for action in range(n_actions):
                igmn.learn(one_update(cells, int(cell), noisy, action))
    q = np.array([igmn.recall(np.eye(cells)[c], cells) for c in range(cells)])
    return [float(np.polyfit(truth[:, a], q[:, a], 1)[0]) for a in range(n_actions)]


def main() -> None:
    for label, kwargs, joint in WAYS:
        print(f"{label}: " + "; ".join(run(kwargs, joint)))
    # Under "keep" an entry missing from an update keeps its mean and variance, and its covariances with
    # the observed entries decay by sqrt(1 - w); observed, they move to (1 - w) c + w C. At equilibrium,
    # with the entry observed in a share f of the updates, c = f C / (f + (1 - f) / 2) = 2 f / (1 + f) C,
    # while the state's variance is exact: each action's slope on the state is shrunk by 2 f / (1 + f).
    for name, kwargs in (("keep", {}), ("impute", {"igmn_kwargs": {"missing_covariance": "impute"}})):
        for n_actions in (1, 2, 4):
            f = 1.0 / n_actions
            measured = ", ".join(f"{v:.3f}" for v in slopes(kwargs, n_actions))
            print(f"{name}, {n_actions} action(s) learned: slopes {measured} (2f/(1+f) = {2 * f / (1 + f):.3f})")


if __name__ == "__main__":
    main()
