"""Soak: the estimator through adversarial streams and QIGMN through a long run, checked as they go.

Estimator streams (``--updates`` learn calls in all, split evenly): values at scales from 1e-8 to 1e8,
one point repeated, collinear points, random NaN patterns, and a dim that never varies. After every
``--check-every`` updates: every parameter finite, every precision positive definite (a Cholesky
factorisation succeeds) and its tracked log-determinant within 1e-6 of ``slogdet``. After each stream
"learning continues": the model then learns a clean linear relation, and its recall error on it must
fall. QIGMN (its constructor defaults) trains for ``--env-steps`` steps with the same checks, and its
returns are compared early and late. An env that emits NaN mid-run must raise a ValueError naming the
step, and the model as it was saves, loads and keeps learning. Peak memory is the process's max RSS.

    python benchmarks/soak.py --updates 1000000 --env-steps 1000000 --report docs/reliability.md
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sb3_qigmn import IGMN

ROOT = Path(__file__).resolve().parents[1]
DIM = 6


def current_rss_mib() -> float:
    """The process's resident set size now, MiB (``VmRSS`` of /proc/self/status; NaN elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def peak_rss_mib() -> float:
    """The process's peak resident set size, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def check_estimator(model: IGMN) -> list[str]:
    """What is wrong with the model's parameters (an empty list when nothing is)."""
    problems = []
    for name in ("means_", "precisions_", "log_det_covariances_", "sp_", "v_"):
        if not np.all(np.isfinite(getattr(model, name))):
            problems.append(f"{name} not finite")
    if model.n_components_:
        try:
            np.linalg.cholesky(model.precisions_)
        except np.linalg.LinAlgError:
            problems.append("a precision is not positive definite")
        else:
            sign, log_det_prec = np.linalg.slogdet(model.precisions_)
            drift = np.abs(-log_det_prec - model.log_det_covariances_)
            if np.any(sign <= 0) or np.any(drift > 1e-6 * np.maximum(1.0, np.abs(log_det_prec))):
                problems.append(f"log-determinant drifted by {float(drift.max()):.3g}")
    return problems


# --------------------------------------------------------------------------- streams
def _scales(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
    """Blocks of 1,000 rows, each at a scale drawn log-uniformly in [1e-8, 1e8]."""
    for start in range(0, n, 1000):
        scale = 10.0 ** rng.uniform(-8, 8)
        yield from scale * rng.standard_normal((min(1000, n - start), DIM))


def _repeated(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
    point = rng.standard_normal(DIM)
    for _ in range(n):
        yield point


def _collinear(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
    direction = rng.standard_normal(DIM)
    for t in rng.standard_normal(n):
        yield t * direction


def _nan_patterns(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
    for row in rng.standard_normal((n, DIM)):
        missing = rng.random(DIM) < 0.3
        missing[rng.integers(DIM)] = False  # never all missing
        row[missing] = np.nan
        yield row


def _constant_dim(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
    for row in rng.standard_normal((n, DIM)):
        row[2] = 0.0
        yield row


STREAMS: dict[str, Callable[[np.random.Generator, int], Iterator[np.ndarray]]] = {
    "scales 1e-8..1e8": _scales,
    "one point repeated": _repeated,
    "collinear points": _collinear,
    "NaN patterns (30% missing)": _nan_patterns,
    "a dim that never varies": _constant_dim,
}


def _clean_rmse(model: IGMN, X: np.ndarray) -> float:
    """Recall error of the last dim from the others on clean rows ``X``."""
    return float(np.sqrt(np.mean((model.recall(X[:, :-1])[:, 0] - X[:, -1]) ** 2)))


def _clean_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    """A linear relation: the last dim is a fixed combination of the others plus small noise."""
    X = rng.standard_normal((n, DIM))
    X[:, -1] = X[:, :-1] @ np.linspace(1.0, 2.0, DIM - 1) + 0.01 * rng.standard_normal(n)
    return X


@dataclass
class StreamResult:
    name: str
    updates: int
    seconds: float
    components: int
    problems: list[str] = field(default_factory=list)
    rmse_before: float = math.nan
    rmse_after: float = math.nan


def soak_stream(name: str, n: int, check_every: int, seed: int) -> StreamResult:
    """Learn ``n`` rows of stream ``name``, checking every ``check_every``, then the clean relation."""
    rng = np.random.default_rng(seed)
    model = IGMN(DIM, sigma_ini=1.0, beta=0.1, max_components=16)
    result = StreamResult(name, n, 0.0, 0)
    start = time.perf_counter()
    for i, row in enumerate(STREAMS[name](rng, n), 1):
        model.learn(row)
        if i % check_every == 0 or i == n:
            result.problems += [f"after {i} updates: {p}" for p in check_estimator(model)]
    result.seconds = time.perf_counter() - start
    clean, test = _clean_rows(rng, 5000), _clean_rows(rng, 1000)
    result.rmse_before = _clean_rmse(model, test)
    model.partial_fit(clean)
    result.rmse_after = _clean_rmse(model, test)
    result.problems += [f"after the clean rows: {p}" for p in check_estimator(model)]
    result.components = model.n_components_
    return result


# --------------------------------------------------------------------------- QIGMN
@dataclass
class RunResult:
    steps: int
    seconds: float
    episodes: int
    components: int
    first_mean: float
    last_mean: float
    problems: list[str] = field(default_factory=list)
    env_id: str = "CartPole-v1"
    updates: int = 0  # single-pass updates of all the models (QIGMN._n_updates)
    restarts: int = 0
    frozen_steps: int = 0
    rss_early: float = float("nan")  # RSS (MiB) at the first check past a tenth of the run
    rss_end: float = float("nan")


def soak_qigmn(env_id: str, steps: int, check_every: int, seed: int) -> RunResult:
    """QIGMN with its constructor defaults for ``steps`` env steps, its estimator checked as it goes."""
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_qigmn import QIGMN

    problems: list[str] = []
    returns: list[float] = []
    rss: dict[str, float] = {}
    frozen = [0]

    class Check(BaseCallback):
        def _on_step(self) -> bool:
            returns.extend(float(i["episode"]["r"]) for i in self.locals["infos"] if "episode" in i)
            frozen[0] += int(self.model.frozen_)
            if self.num_timesteps % check_every == 0:
                problems.extend(f"at step {self.num_timesteps}: {p}" for p in check_estimator(self.model.igmn))
                if "early" not in rss and self.num_timesteps >= steps // 10:
                    rss["early"] = current_rss_mib()
            return True

    model = QIGMN(env_id, seed=seed)
    start = time.perf_counter()
    model.learn(steps, callback=Check())
    seconds = time.perf_counter() - start
    problems += [f"at the end: {p}" for p in check_estimator(model.igmn)]
    k = min(100, len(returns) // 2)
    control = model.episode_control
    return RunResult(
        steps, seconds, len(returns), model.n_components_, float(np.mean(returns[:k])), float(np.mean(returns[-k:])),
        problems, env_id, model._n_updates, 0 if control is None else control.n_restarts, frozen[0],
        rss.get("early", float("nan")), current_rss_mib(),
    )  # fmt: skip


def nan_env_recovery(seed: int) -> str:
    """An env that returns NaN at step 300: the error must name the step, and the model must save,
    load and learn on. Returns the error message."""
    import gymnasium as gym

    from sb3_qigmn import QIGMN

    class NaNAt(gym.Wrapper):
        def __init__(self, env: gym.Env, at: int) -> None:
            super().__init__(env)
            self.at, self.count = at, 0

        def step(self, action):  # type: ignore[no-untyped-def]
            obs, reward, terminated, truncated, info = self.env.step(action)
            self.count += 1
            if self.count == self.at:
                obs = np.full_like(obs, np.nan)
            return obs, reward, terminated, truncated, info

    # The episode control off: a default model may freeze on its first 500 after the load, and then
    # "learns on" would test nothing; this way every episode after the load is learned.
    model = QIGMN(NaNAt(gym.make("CartPole-v1"), 300), seed=seed, episode_control=None)
    try:
        model.learn(1000)
    except ValueError as exc:
        message = str(exc)
    else:
        raise AssertionError("the NaN observation was not refused")
    if "step 300" not in message:
        raise AssertionError(f"the error does not name step 300: {message}")
    bad = check_estimator(model.igmn)
    if bad:
        raise AssertionError(f"the model is damaged after the refused step: {bad}")
    with tempfile.TemporaryDirectory() as tmp:
        model.save(Path(tmp) / "model")
        loaded = QIGMN.load(Path(tmp) / "model", env=gym.make("CartPole-v1"))
    before = loaded._n_updates  # the algorithm's count: a restart replaces the estimator and its counters
    loaded.learn(2000)
    if loaded._n_updates <= before or check_estimator(loaded.igmn):
        raise AssertionError("the loaded model did not learn on")
    return message


# --------------------------------------------------------------------------- report
def report(
    streams: list[StreamResult], runs: list[RunResult], nan_message: str, command: str, rss: float
) -> str:  # fmt: skip
    lines = [
        "# Reliability: the soak",
        "",
        "Generated by `benchmarks/soak.py`; do not edit by hand. Command:",
        "",
        f"    {command}",
        "",
        "Every check: all parameters finite, every precision positive definite (Cholesky) with its tracked",
        "log-determinant within 1e-6 of `slogdet`. 'Learning continues': after the stream, the model learns",
        "5,000 rows of a clean linear relation and its recall RMSE on 1,000 fresh rows must fall.",
        "",
        "## The estimator (D = 6, beta 0.1, at most 16 components)",
        "",
        "| stream | updates | updates/s | components | problems | RMSE before / after the clean rows |",
        "|---|---|---|---|---|---|",
    ]
    for s in streams:
        lines.append(
            f"| {s.name} | {s.updates:,} | {s.updates / s.seconds:,.0f} | {s.components} | "
            f"{len(s.problems)} | {s.rmse_before:.3g} / {s.rmse_after:.3g} |"
        )
    if runs:
        lines += [
            "",
            "## QIGMN, constructor defaults",
            "",
            "Updates: single-pass updates over all the models of the run (each restart builds a new one);",
            "frozen: the steps played with learning frozen. RSS: the resident memory a tenth into the run and",
            "at its end (bounded memory: no growth between them).",
            "",
            "| env | steps | steps/s | episodes | updates | restarts | frozen steps | components | problems "
            "| RSS MiB, 10% / end | mean return, first / last 100 episodes |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
            *[
                f"| {r.env_id} | {r.steps:,} | {r.steps / r.seconds:,.0f} | {r.episodes:,} | {r.updates:,} | "
                f"{r.restarts:,} | {r.frozen_steps:,} | {r.components} | {len(r.problems)} | "
                f"{r.rss_early:,.0f} / {r.rss_end:,.0f} | {r.first_mean:.1f} / {r.last_mean:.1f} |"
                for r in runs
            ],
        ]
    problems = [p for s in streams for p in s.problems] + [p for r in runs for p in r.problems]
    lines += [
        "",
        "## Bad input mid-run",
        "",
        "An env that returns a NaN observation at its 300th step: QIGMN raises",
        "",
        f"> {nan_message}",
        "",
        "and the model as it was before that step passes every check, saves, loads and learns 2,000 more steps",
        "(this model has the episode control off, so that every episode after the load is learned).",
        "",
        f"Peak memory (max RSS of the process, everything above included): {rss:,.0f} MiB.",
        "",
        f"Problems found: {len(problems)}." + ("" if not problems else " First ones: " + "; ".join(problems[:5])),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--updates", type=int, default=1_000_000, help="estimator updates over all streams")
    parser.add_argument("--env-steps", type=int, default=1_000_000, help="QIGMN env steps (0: skip)")
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "Acrobot-v1"], help="QIGMN's soak envs")
    parser.add_argument("--check-every", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report", help="write the markdown report here (e.g. docs/reliability.md)")
    args = parser.parse_args()
    per_stream = args.updates // len(STREAMS)
    streams = []
    for i, name in enumerate(STREAMS):
        streams.append(soak_stream(name, per_stream, args.check_every, args.seed + i))
        s = streams[-1]
        print(f"{name}: {s.updates} updates, {s.seconds:.0f} s, {len(s.problems)} problems, "
              f"RMSE {s.rmse_before:.3g} -> {s.rmse_after:.3g}", flush=True)  # fmt: skip
    runs = []
    for env_id in args.envs if args.env_steps else []:
        runs.append(soak_qigmn(env_id, args.env_steps, args.check_every, args.seed))
        r = runs[-1]
        print(f"QIGMN {env_id}: {r.steps} steps, {r.seconds:.0f} s, {len(r.problems)} problems", flush=True)
    nan_message = nan_env_recovery(args.seed)
    command = "python " + " ".join(["benchmarks/soak.py", *sys.argv[1:]])
    text = report(streams, runs, nan_message, command, peak_rss_mib())
    if args.report:
        Path(args.report).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
