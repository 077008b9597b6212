"""Does the estimator still compute what it did? Outputs on fixed streams, saved and compared across commits.

A speed change must keep the estimator's outputs (the speed issue: agreement to 1e-10). This script
learns a fixed set of streams (the soak's adversarial ones, rows with missing entries under "keep"
and "impute", several components at D=6 and D=64) and records the fitted arrays, the counters and
recalls on probe inputs. Run it on the old commit with ``--save``, then on the new one with
``--compare``; the comparison prints the largest relative difference per stream and exits non-zero
above ``--tol``.

    git worktree add /tmp/old <commit> && PYTHONPATH=/tmp/old python benchmarks/agreement.py --save /tmp/old.npz
    python benchmarks/agreement.py --compare /tmp/old.npz
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from soak import STREAMS  # noqa: E402

from sb3_qigmn import IGMN  # noqa: E402

ROWS = 4000


def _q_rows(rng: np.random.Generator, n: int, dim: int = 6, n_q: int = 2) -> Iterator[np.ndarray]:
    """Q-learning rows: a state, one action's target, NaN for the other actions (as QIGMN learns)."""
    for _ in range(n):
        row = np.full(dim, np.nan)
        row[: dim - n_q] = rng.standard_normal(dim - n_q)
        row[dim - n_q + rng.integers(n_q)] = 10.0 * rng.standard_normal()
        yield row


def _clusters(dim: int) -> Callable[[np.random.Generator, int], Iterator[np.ndarray]]:
    """Rows around 8 far-apart centres: several components, each updated."""

    def stream(rng: np.random.Generator, n: int) -> Iterator[np.ndarray]:
        centres = rng.normal(scale=30.0, size=(8, dim))
        yield from centres[rng.integers(8, size=n)] + rng.standard_normal((n, dim))

    return stream


# name -> (stream, dim, IGMN keyword arguments)
CASES: dict[str, tuple[Callable[[np.random.Generator, int], Iterator[np.ndarray]], int, dict]] = {
    **{f"soak: {name}": (stream, 6, {"sigma_ini": 1.0, "beta": 0.1, "max_components": 16})
       for name, stream in STREAMS.items()},
    "Q rows, keep, K=1": (_q_rows, 6, {"sigma_ini": 5.0, "beta": 0.1, "max_components": 1}),
    "Q rows, keep, K<=8": (_q_rows, 6, {"sigma_ini": 1.0, "beta": 0.1, "max_components": 8}),
    "Q rows, impute, K<=8": (_q_rows, 6, {"sigma_ini": 1.0, "beta": 0.1, "max_components": 8,
                                          "missing_covariance": "impute"}),
    "clusters D=6, K<=16": (_clusters(6), 6, {"sigma_ini": 5.0, "beta": 1e-3, "max_components": 16}),
    "clusters D=64, K<=16": (_clusters(64), 64, {"sigma_ini": 5.0, "beta": 1e-3, "max_components": 16}),
}  # fmt: skip


def outputs(name: str, seed: int = 0) -> dict[str, np.ndarray]:
    """The fitted arrays, counters and probe recalls after learning case ``name``'s stream."""
    stream, dim, kwargs = CASES[name]
    rng = np.random.default_rng(seed)
    model = IGMN(dim, **kwargs)
    for x in stream(rng, ROWS):
        model.learn(x)
    probes = rng.standard_normal((64, dim // 2))
    mean, cov = model.recall(probes, dim // 2, return_cov=True)
    out = {k: np.asarray(getattr(model, k), dtype=float) for k in ("means_", "precisions_", "log_det_covariances_")}
    counters = ("n_created_", "n_pruned_", "n_updates_", "n_pd_clipped_", "n_rejected_", "n_repaired_")
    out["counters"] = np.array([getattr(model, k) for k in counters], dtype=float)
    out["recall_mean"], out["recall_cov"] = mean, cov
    return out


def max_relative_difference(old: np.ndarray, new: np.ndarray) -> float:
    """``max |new - old| / max(1, |old|)`` entrywise; inf when the shapes or the NaN entries differ."""
    if old.shape != new.shape or not np.array_equal(np.isnan(old), np.isnan(new)):
        return float("inf")
    seen = ~np.isnan(old)
    if not seen.any():
        return 0.0
    return float(np.max(np.abs(new[seen] - old[seen]) / np.maximum(1.0, np.abs(old[seen]))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", help="write this commit's outputs to this .npz")
    group.add_argument("--compare", help="compare this commit's outputs with those in this .npz")
    parser.add_argument("--tol", type=float, default=1e-10)
    args = parser.parse_args()
    results = {f"{name}|{key}": value for name in CASES for key, value in outputs(name).items()}
    if args.save:
        np.savez(args.save, **results)
        print(f"saved {len(results)} arrays of {len(CASES)} cases to {args.save}")
        return
    saved = np.load(args.compare)
    worst = 0.0
    for name in CASES:
        keys = [k for k in results if k.startswith(name + "|")]
        diffs = {k.split("|")[1]: max_relative_difference(saved[k], results[k]) for k in keys}
        case_worst = max(diffs.values())
        worst = max(worst, case_worst)
        print(f"{name:<40} max relative difference {case_worst:9.2e}  ({max(diffs, key=diffs.get)})")
    print(f"worst {worst:.2e} (tolerance {args.tol:.0e}): {'AGREE' if worst <= args.tol else 'DIFFER'}")
    sys.exit(0 if worst <= args.tol else 1)


if __name__ == "__main__":
    main()
