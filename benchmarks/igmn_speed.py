"""Throughput of IGMN.learn / IGMN.recall against the naive covariance-form IGMN and one batched inversion.

The naive version (``sb3_qigmn.reference.NaiveIGMN``) applies the same rule but
inverts each covariance at every update (O(K D^3)); the fast one updates the
precision by rank-one steps (O(K D^2)).  Both are timed in the same process on
the same stream, one BLAS thread, and the ratio is printed per size. The last
columns compare learn and (cold) recall with one batched ``np.linalg.inv`` of the
model's K precisions, timed in the same process: an update must cost far less
than one inversion (the speed issue's target: at least 4x at D=64, K=16).

    python benchmarks/igmn_speed.py            # full grid
    python benchmarks/igmn_speed.py --quick    # a smaller grid
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, as the issue asks

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from sb3_qigmn import IGMN  # noqa: E402
from sb3_qigmn.reference import NaiveIGMN  # noqa: E402


def _calls_per_second(fn: Callable[[int], object], n_items: int, budget: float) -> float:
    """Run ``fn(i)`` for i = 0, 1, ... until ``budget`` seconds pass; best of 3 rounds."""
    best = 0.0
    for _ in range(3):
        start, i = time.perf_counter(), 0
        while True:
            fn(i % n_items)
            i += 1
            elapsed = time.perf_counter() - start
            if elapsed >= budget / 3:
                break
        best = max(best, i / elapsed)
    return best


def _models(dim: int, k: int, seed: int) -> tuple[IGMN, NaiveIGMN, np.ndarray]:
    """Two models with exactly ``k`` components and a stream that updates them all."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=50.0, size=(k, dim))
    kwargs = {"beta": 1e-3, "max_components": k}
    fast, naive = IGMN(dim, 5.0, **kwargs), NaiveIGMN(dim, 5.0, **kwargs)
    for c in centres:  # far apart: each creates a component
        fast.learn(c)
        naive.learn(c)
    assert fast.n_components_ == naive.n_components_ == k
    stream = centres[rng.integers(k, size=2000)] + rng.normal(size=(2000, dim))
    return fast, naive, stream


def _cold_recall(model: IGMN, x_in: np.ndarray) -> np.ndarray:
    # As after an update, which replaces the parameter arrays: a new means_ array (cheap to copy, unlike the
    # (K, D, D) precisions) makes both the cached terms and the single-row route's record stale.
    model.means_ = model.means_.copy()
    return model.recall(x_in)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[4, 6, 8, 16, 32, 64, 128])
    parser.add_argument("--components", type=int, nargs="+", default=[1, 8, 16, 32])
    parser.add_argument("--budget", type=float, default=0.6, help="seconds per measurement")
    parser.add_argument("--quick", action="store_true", help="dims 4 6 16 64, K 1 8, shorter budget")
    args = parser.parse_args()
    if args.quick:
        args.dims, args.components, args.budget = [4, 6, 16, 64], [1, 16], 0.3

    machine = platform.processor() or platform.machine()
    print(f"# IGMN throughput, calls/s (1 BLAS thread) on {machine}, numpy {np.__version__}")
    print("# recall: one row, the first dim//2 entries as inputs; 'fast' recomputes its per-component terms")
    print("# every call (as right after a learn), 'cached' reuses them (model unchanged, e.g. acting between passes)")
    header = (
        f"{'dim':>4} {'K':>3} | {'learn fast':>11} {'learn naive':>11} {'speedup':>8} | "
        f"{'recall fast':>11} {'cached':>9} {'recall naive':>12} {'speedup':>8} | "
        f"{'inv(K)':>8} {'learn/inv':>9} {'recall/inv':>10}"
    )
    print(header)
    print("-" * len(header))
    for dim in args.dims:
        for k in args.components:
            lf, ln, rf, rc, rn, inv = _measure(dim, k, args.budget)
            print(
                f"{dim:>4} {k:>3} | {lf:>11,.0f} {ln:>11,.0f} {lf / ln:>7.1f}x | "
                f"{rf:>11,.0f} {rc:>9,.0f} {rn:>12,.0f} {rf / rn:>7.1f}x | "
                f"{inv:>8,.0f} {lf / inv:>8.2f}x {rf / inv:>9.2f}x",
                flush=True,
            )


def _measure(dim: int, k: int, budget: float) -> tuple[float, float, float, float, float, float]:
    """learn fast, learn naive, recall fast (cold), recall fast (cached), recall naive, one batched
    inversion of the K precisions; calls/s."""
    fast, naive, stream = _models(dim, k, seed=dim * 100 + k)
    x_in = stream[:, : dim // 2]
    out_mask = np.arange(dim) >= dim // 2
    n = len(stream)
    learn_fast = _calls_per_second(lambda i: fast.learn(stream[i]), n, budget)
    learn_naive = _calls_per_second(lambda i: naive.learn(stream[i]), n, budget)
    recall_cached = _calls_per_second(lambda i: fast.recall(x_in[i]), n, budget)
    recall_cold = _calls_per_second(lambda i: _cold_recall(fast, x_in[i]), n, budget)
    recall_naive = _calls_per_second(lambda i: naive.conditional(stream[i], out_mask), n, budget)
    precisions = fast.precisions_.copy()
    inversion = _calls_per_second(lambda i: np.linalg.inv(precisions), n, budget)
    return learn_fast, learn_naive, recall_cold, recall_cached, recall_naive, inversion


if __name__ == "__main__":
    main()
