"""Probe (research record): a published threshold > 0 on a task that has paid no reward > 0.

CartPole with Sutton and Barto's reward (gymnasium's ``sutton_barto_reward=True``: 0 a step, -1 at the fall,
0 for an episode that reaches the time limit) keeps the published ``reward_threshold`` of 475. While every
reward is <= 0 no return exceeds 0, so that threshold is out of reach for good: before this probe no model
was ever kept there, and every episode was a fresh random linear prior, because ``unreached_episodes`` gave
way to the adaptive threshold only on a task that pays rewards > 0.
The arms:

* ``defaults``: the package as it is (since this probe: the switch at the first judged return while no reward
  > 0 was paid, when the published threshold is > 0; ``EpisodeControl.give_up_unreached``);
* ``no_switch``: the rule before it, no switch while every reward seen is <= 0 (``_CostsKeepControl``);
* ``after_20``: the switch after the same 20 judged returns as on a task that pays rewards (``_After20Control``).

Tasks (``--task``): ``sb`` CartPole-v1 with that reward, ``sb_v0`` CartPole-v0 with it, ``sb_short`` and
``sb_push`` the tuning physics (pole length 0.25; force 15) with it, ``fl``/``fl_det`` FrozenLake-v1
slippery and not (a reward > 0 only at the goal, so the switch can act there before the first success),
``taxi`` Taxi-v4 (-1 a step, -10 for an illegal move, +20 for a delivery; threshold 8).
One JSON line per seed and arm, then a summary per arm: mean training return and episode length of the
first and last 100 of 300 episodes.

    python docs/research/costs_above_zero.py --task sb_short --seeds 2938-2949

Run it with ``PYTHONPATH=<worktree>`` to measure another version of the package.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

EPISODES = 300


def _make(task: str) -> Any:
    import gymnasium as gym
    from generality import _cartpole

    makers = {
        "sb": lambda: gym.make("CartPole-v1", sutton_barto_reward=True),
        "sb_v0": lambda: gym.make("CartPole-v0", sutton_barto_reward=True),
        "sb_short": lambda: _cartpole(length=0.25)(sutton_barto_reward=True),
        "sb_push": lambda: _cartpole(force_mag=15.0)(sutton_barto_reward=True),
        "fl": lambda: gym.make("FrozenLake-v1"),
        "fl_det": lambda: gym.make("FrozenLake-v1", is_slippery=False),
        "taxi": lambda: gym.make("Taxi-v4"),
    }
    return makers[task]()


def _control(arm: str, threshold: float | None) -> Any:
    from sb3_qigmn.episode_control import EpisodeControl

    class _CostsKeepControl(EpisodeControl):
        """The rule before the probe: no switch while every reward seen is <= 0."""

        def give_up_unreached(self, max_reward: float) -> Any:
            return None if max_reward <= 0.0 else super().give_up_unreached(max_reward)

    class _After20Control(EpisodeControl):
        """While every reward seen is <= 0 and the threshold is > 0, the switch after 20 judged returns."""

        def give_up_unreached(self, max_reward: float) -> Any:
            if max_reward <= 0.0 and self.freeze_threshold is not None and self.freeze_threshold > 0.0:
                max_reward = 1.0  # judged as on a task that pays rewards: after unreached_episodes returns
            return super().give_up_unreached(max_reward)

    if arm == "defaults":
        return "auto"
    control = EpisodeControl.default(threshold)
    control.__class__ = _CostsKeepControl if arm == "no_switch" else _After20Control
    return control


def run(job: tuple[str, str, int]) -> dict[str, Any]:
    task, arm, seed = job
    import numpy as np
    import torch
    from several_envs import EndedReturns

    from sb3_qigmn import QIGMN

    class _Lengths(EndedReturns):
        def __init__(self, n: int) -> None:
            super().__init__(n)
            self.lengths: list[int] = []

        def _on_step(self) -> bool:
            self.lengths += [int(i["episode"]["l"]) for i in self.locals["infos"] if "episode" in i]
            return super()._on_step()

    torch.set_num_threads(1)
    env = _make(task)
    model = QIGMN(env, seed=seed, episode_control=_control(arm, env.spec.reward_threshold))
    recorder = _Lengths(EPISODES)
    model.learn(500 * EPISODES, callback=recorder)
    r, lengths = np.array(recorder.returns[:EPISODES]), np.array(recorder.lengths[:EPISODES])
    return {
        "task": task,
        "arm": arm,
        "seed": seed,
        "episodes": len(r),
        "first100": round(float(r[:100].mean()), 3),
        "last100": round(float(r[-100:].mean()), 3),
        "length_first100": round(float(lengths[:100].mean()), 1),
        "length_last100": round(float(lengths[-100:].mean()), 1),
        "switched": model.episode_control.freeze_threshold is None,
    }


def main() -> None:
    from episodes_to_solve import parse_seeds
    from several_envs import run_arms

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="sb", choices=["sb", "sb_v0", "sb_short", "sb_push", "fl", "fl_det", "taxi"])
    parser.add_argument("--seeds", nargs="+", default=["2938-2949"])
    parser.add_argument("--arms", nargs="+", default=["defaults", "no_switch", "after_20"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(args.task, arm, seed) for arm in args.arms for seed in parse_seeds(args.seeds)]
    rows = run_arms(run, jobs, args.workers)
    for arm in args.arms:
        mine = [r for r in rows if r["arm"] == arm]
        print(
            f"{args.task} {arm}: switched {sum(r['switched'] for r in mine)}/{len(mine)}, "
            f"first-100 {statistics.mean(r['first100'] for r in mine):.3f} "
            f"(length {statistics.mean(r['length_first100'] for r in mine):.1f}), "
            f"last-100 {statistics.mean(r['last100'] for r in mine):.3f} "
            f"(length {statistics.mean(r['length_last100'] for r in mine):.1f})"
        )


if __name__ == "__main__":
    main()
