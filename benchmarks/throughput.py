"""Training throughput, as ratios to SB3's own off-policy loop with random actions, in one process.

The reference row is DQN with ``learning_starts`` beyond the run: SB3's ``collect_rollouts`` with random
actions and no training, i.e. what any SB3 off-policy algorithm costs before its own work. Every other
figure is printed as its rate over the reference's, measured in the same process with one torch/BLAS
thread (the machine is shared: read the ratios, not the rates). Rows:

- QIGMN with its constructor defaults, and with the CartPole-v1 zoo entry, over their first ``--steps``;
- QIGMN acting only (frozen after 3 episodes);
- ``IGMN.learn`` on its own at D=6 and D=64 with one component (calls/s over the reference's steps/s);
- DQN and PPO with their library defaults, for scale.

With ``--zoo-run`` the zoo entry trains its whole ``n_timesteps`` (one ``learn()`` call), with the reference
run for ``--block`` steps after every ``--block`` steps of it, timed apart.

    python benchmarks/throughput.py                 # 30,000 steps each, 3 rounds
    python benchmarks/throughput.py --zoo-run       # plus the whole zoo run (150,000 steps)
    python benchmarks/throughput.py --zoo-run --rounds 0   # the whole zoo run alone
    python benchmarks/throughput.py --planner --steps 10000   # only IGMNPlanner on MountainCar-v0
    python benchmarks/throughput.py --task Taxi-v4 --steps 3000   # only the defaults on another task

Every row is timed right after its own reference run, in rounds, and the median of the per-round ratios
is printed: the machine's load moves between rows, and a ratio to a reference taken minutes earlier
measures the load, not the code.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch as th  # noqa: E402
import yaml  # noqa: E402
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from sb3_qigmn import IGMN, QIGMN, IGMNPlanner  # noqa: E402
from sb3_qigmn.zoo import DEFAULT_CONFIG, DEFAULT_CONFIGS  # noqa: E402

PLANNER_CONFIG = DEFAULT_CONFIGS["igmn_planner"]


def zoo_kwargs(env_id: str, config: Path = DEFAULT_CONFIG) -> dict[str, Any]:
    """Keyword arguments of the packaged zoo config entry (without the zoo-only keys): QIGMN's by default."""
    entry = yaml.safe_load(config.read_text())[env_id]
    return {k: v for k, v in entry.items() if k not in ("n_timesteps", "policy", "n_envs", "env_kwargs")}


def steps_per_second(make: Callable[[], Any], steps: int) -> float:
    """Env steps/s of ``make().learn(steps)``."""
    model = make()
    start = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - start)


def learn_calls_per_second(dim: int, n: int = 5000, seed: int = 0) -> float:
    """``IGMN.learn`` calls/s on a stream around one component (every update a full rank-one step)."""
    rng = np.random.default_rng(seed)
    model = IGMN(dim, 5.0, beta=1e-3, max_components=1)
    stream = rng.normal(size=(n, dim))
    model.learn(stream[0])
    start = time.perf_counter()
    for x in stream[1:]:
        model.learn(x)
    return (n - 1) / (time.perf_counter() - start)


def reference_model(seed: int, env_id: str = "CartPole-v1") -> DQN:
    """SB3's off-policy loop with random actions: DQN that never reaches its ``learning_starts``."""
    return DQN("MlpPolicy", env_id, seed=seed, device="cpu", learning_starts=10**9)


def reference(steps: int, seed: int, env_id: str = "CartPole-v1") -> float:
    """Steps/s of the reference loop (:func:`reference_model`)."""
    return steps_per_second(lambda: reference_model(seed, env_id), steps)


def planner_rows(steps: int, seed: int) -> None:
    """IGMNPlanner on MountainCar-v0 with its zoo entry, against the reference on MountainCar-v0."""
    kwargs = zoo_kwargs("MountainCar-v0", PLANNER_CONFIG)
    ref = reference(steps, seed, "MountainCar-v0")
    rate = steps_per_second(lambda: IGMNPlanner("MountainCar-v0", seed=seed, **kwargs), steps)
    print(f"{'MountainCar-v0 reference':<52} {ref:9,.0f} steps/s   1.00x")
    print(f"{'IGMNPlanner, MountainCar-v0 zoo entry':<52} {rate:9,.0f} steps/s {rate / ref:6.2f}x")


Rows = list[tuple[str, Callable[[], float]]]


def measure_rows(
    rows: Rows, steps: int, seed: int, rounds: int, env_id: str = "CartPole-v1"
) -> tuple[list[float], dict[str, list[float]], dict[str, list[float]]]:
    """Each row's rate and ratio in ``rounds`` rounds, each right after a reference run on ``env_id``.

    Each round measures the reference just before each row, so a row's ratio is taken against the
    machine as it was a few seconds earlier; the median over rounds damps the shared machine's swings.

    :return: the reference rates, and per row name its rates and its ratios (one per round each)
    """
    ratios: dict[str, list[float]] = {name: [] for name, _ in rows}
    rates: dict[str, list[float]] = {name: [] for name, _ in rows}
    refs: list[float] = []
    for _ in range(rounds):
        for name, measure in rows:
            ref = reference(steps, seed, env_id)
            rate = measure()
            refs.append(ref)
            rates[name].append(rate)
            ratios[name].append(rate / ref)
    return refs, rates, ratios


def print_rows(label: str, refs: list[float], rates: dict[str, list[float]], ratios: dict[str, list[float]]) -> None:
    """The reference's median rate, then each row's median rate and median ratio (range in brackets)."""
    print(f"{label:<52} {np.median(refs):9,.0f} steps/s   1.00x")
    for name, r in ratios.items():
        unit = "calls/s" if "calls" in name else "steps/s"
        digits = 3 if max(r) < 0.1 else 2  # a row far slower than the reference: 0.04x says too little
        spread = f"[{min(r):.{digits}f}-{max(r):.{digits}f}]"
        print(f"{name:<52} {np.median(rates[name]):9,.0f} {unit} {np.median(r):6.{digits}f}x  {spread}")


def task_rows(env_id: str, steps: int, seed: int, rounds: int) -> None:
    """QIGMN's constructor defaults on ``env_id`` over their first ``steps``, against the reference on the
    same task, in rounds (as the CartPole rows)."""
    rows: Rows = [
        (f"QIGMN, constructor defaults, {env_id}", lambda: steps_per_second(lambda: QIGMN(env_id, seed=seed), steps))
    ]
    print_rows(f"{env_id} reference", *measure_rows(rows, steps, seed, max(rounds, 1), env_id))


def warm_up(seed: int) -> None:
    """A short QIGMN run and IGMN stream first: numba loads its cached kernels on first use (a tenth of a
    second each), which is not a step's cost. Without this the first row that uses a kernel pays for it."""
    QIGMN("CartPole-v1", seed=seed).learn(600)
    learn_calls_per_second(6, n=50)


class InterleavedReference(BaseCallback):
    """Runs the reference loop for ``block`` steps after every ``block`` steps of the model it is given to,
    and keeps that time apart: the two runs then share the machine's swings over a long run.

    The model under test keeps its one ``learn()`` call (its schedules see the whole budget); only its
    callback's own cost (one call per step, counted against it) is added.
    """

    def __init__(self, block: int, seed: int) -> None:
        super().__init__()
        self.block = block
        self.reference = reference_model(seed)
        self.paused = 0.0  # seconds spent in the reference's blocks

    def _on_step(self) -> bool:
        if self.n_calls % self.block == 0:
            start = time.perf_counter()
            self.reference.learn(self.block, reset_num_timesteps=False)
            self.paused += time.perf_counter() - start
        return True


def whole_zoo_run(budget: int, seed: int, block: int) -> tuple[float, float]:
    """Steps/s of the CartPole-v1 zoo entry over its whole budget and of the reference, interleaved in blocks."""
    model = QIGMN("CartPole-v1", seed=seed, **zoo_kwargs("CartPole-v1"))
    interleaved = InterleavedReference(block, seed)
    start = time.perf_counter()
    model.learn(budget, callback=interleaved)
    own = time.perf_counter() - start - interleaved.paused
    return model.num_timesteps / own, interleaved.reference.num_timesteps / interleaved.paused


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=3, help="rounds of every row; the median ratio is printed")
    parser.add_argument("--zoo-run", action="store_true", help="also the zoo entry's whole n_timesteps")
    parser.add_argument("--block", type=int, default=10_000, help="--zoo-run: steps per interleaved block")
    parser.add_argument("--planner", action="store_true", help="only IGMNPlanner on MountainCar-v0 (its first --steps)")
    parser.add_argument("--task", help="only the constructor defaults on this env id (its first --steps), in rounds")
    args = parser.parse_args()
    th.set_num_threads(1)
    warm_up(args.seed)
    if args.planner:
        planner_rows(args.steps, args.seed)
        return
    if args.task:
        task_rows(args.task, args.steps, args.seed, args.rounds)
        return
    rows: Rows = [
        ("QIGMN, constructor defaults", lambda: steps_per_second(
            lambda: QIGMN("CartPole-v1", seed=args.seed), args.steps)),
        ("QIGMN, CartPole-v1 zoo entry", lambda: steps_per_second(
            lambda: QIGMN("CartPole-v1", seed=args.seed, **zoo_kwargs("CartPole-v1")), args.steps)),
        ("QIGMN acting only (frozen after 3 episodes)", lambda: steps_per_second(
            lambda: QIGMN("CartPole-v1", seed=args.seed,
                          episode_control={"freeze_threshold": -1.0, "freeze_window": 3}), args.steps)),
        ("IGMN.learn alone, D=6, K=1 (calls/s)", lambda: learn_calls_per_second(6)),
        ("IGMN.learn alone, D=64, K=1 (calls/s)", lambda: learn_calls_per_second(64)),
        ("DQN, library defaults", lambda: steps_per_second(
            lambda: DQN("MlpPolicy", "CartPole-v1", seed=args.seed, device="cpu"), args.steps)),
        ("PPO, library defaults", lambda: steps_per_second(
            lambda: PPO("MlpPolicy", "CartPole-v1", seed=args.seed, device="cpu"), args.steps)),
    ]  # fmt: skip
    if args.rounds > 0:  # --rounds 0 --zoo-run: the whole zoo run alone
        measured = measure_rows(rows, args.steps, args.seed, args.rounds)
        header = f"# {args.rounds} rounds; rates are medians, ratios the median of the per-round ratios"
        print(header, "(range in brackets)")
        print_rows("SB3 off-policy loop, random actions (reference)", *measured)
    if args.zoo_run:
        budget = int(yaml.safe_load(DEFAULT_CONFIG.read_text())["CartPole-v1"]["n_timesteps"])
        zoo, ref_long = whole_zoo_run(budget, args.seed, args.block)
        print(f"{'whole zoo run (' + format(budget, ',') + ' steps), reference':<52} {ref_long:9,.0f} steps/s   1.00x")
        print(f"{'whole zoo run, QIGMN CartPole-v1 zoo entry':<52} {zoo:9,.0f} steps/s {zoo / ref_long:6.2f}x")


if __name__ == "__main__":
    main()
