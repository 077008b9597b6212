"""Training throughput on CartPole-v1: QIGMN (defaults) beside SB3's DQN and PPO defaults, one core.

Each algorithm is built with its library defaults (``QIGMN("CartPole-v1")``,
``DQN("MlpPolicy", "CartPole-v1")``, ``PPO("MlpPolicy", "CartPole-v1")``) and
trained for the same number of env steps in this process; the script prints
env steps per second of ``learn()`` and the ratio to QIGMN, then evaluates the
QIGMN model greedily over 20 episodes.  A fourth row trains QIGMN with the tuned
CartPole-v1 entry of ``zoo_configs/qigmn.yml`` (what the zoo launcher runs).

Two more rows bound what any training can reach inside SB3's off-policy loop: QIGMN
frozen after its first 3 episodes (it only acts, with the handful of components
those episodes made), and DQN with ``learning_starts`` beyond the run (it only acts).

    python benchmarks/throughput.py            # 20,000 steps each
    python benchmarks/throughput.py --steps 5000
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import torch as th
import yaml
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_qigmn import QIGMN
from sb3_qigmn.zoo import DEFAULT_CONFIG


def _zoo_kwargs(env_id: str) -> dict[str, Any]:
    """QIGMN keyword arguments of the packaged zoo config entry (without the zoo-only keys)."""
    entry = yaml.safe_load(DEFAULT_CONFIG.read_text())[env_id]
    return {k: v for k, v in entry.items() if k not in ("n_timesteps", "policy", "n_envs", "env_kwargs")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    rates: dict[str, float] = {}
    models = {}
    for name, make in [
        ("QIGMN", lambda: QIGMN("CartPole-v1", seed=args.seed)),
        ("DQN", lambda: DQN("MlpPolicy", "CartPole-v1", seed=args.seed, device="cpu")),
        ("PPO", lambda: PPO("MlpPolicy", "CartPole-v1", seed=args.seed, device="cpu")),
        ("QIGMN (zoo config)", lambda: QIGMN("CartPole-v1", seed=args.seed, **_zoo_kwargs("CartPole-v1"))),
        # freeze_threshold below any return: frozen once 3 episodes are in, then acting only
        (
            "QIGMN acting only",
            lambda: QIGMN(
                "CartPole-v1", seed=args.seed, episode_control={"freeze_threshold": -1.0, "freeze_window": 3}
            ),
        ),
        (
            "DQN acting only",
            lambda: DQN("MlpPolicy", "CartPole-v1", seed=args.seed, device="cpu", learning_starts=10**9),
        ),
    ]:
        model = make()
        start = time.perf_counter()
        model.learn(args.steps)
        rates[name] = model.num_timesteps / (time.perf_counter() - start)
        models[name] = model
        print(f"{name:>18}: {rates[name]:8,.0f} env steps/s  ({model.num_timesteps} steps)", flush=True)
    for name in ("DQN", "PPO"):
        print(
            f"QIGMN / {name}: {rates['QIGMN'] / rates[name]:.2f}x, zoo-config QIGMN / {name}: "
            f"{rates['QIGMN (zoo config)'] / rates[name]:.2f}x"
        )
    print(f"acting only, QIGMN / DQN: {rates['QIGMN acting only'] / rates['DQN acting only']:.2f}x")
    qigmn = models["QIGMN"]
    mean, std = evaluate_policy(qigmn, qigmn.get_env(), n_eval_episodes=20, deterministic=True)
    print(
        f'QIGMN("CartPole-v1", seed={args.seed}).learn({args.steps}): greedy evaluation over 20 episodes '
        f"{mean:.1f} +/- {std:.1f}, {qigmn.igmn.n_components_} components"
    )


if __name__ == "__main__":
    main()
