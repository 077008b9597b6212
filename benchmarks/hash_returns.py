"""Hash the training returns of every shipped zoo entry: the check that a refactor keeps behaviour.

Each (entry, seed) is trained through rl_zoo3's ExperimentManager (``episodes_to_solve.run_one``) for
``--episodes`` episodes, never stopped at the solve, and the exact returns are hashed (SHA-256 of
their ``repr``). The script prints one hash per entry and one over all of them; run it on two commits
and compare.

    python benchmarks/hash_returns.py --seeds 0-2 --episodes 30
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes_to_solve import ALGO_CONFIGS, parse_seeds, run_one  # noqa: E402


def shipped_entries() -> list[tuple[str, str]]:
    """(algo, env id) of every entry in the project's zoo configs."""
    return [(algo, env) for algo, path in ALGO_CONFIGS.items() for env in yaml.safe_load(path.read_text())]


def returns_hash(returns: list[float]) -> str:
    """First 16 hex digits of the SHA-256 of the returns' exact ``repr``."""
    return hashlib.sha256(repr([float(r) for r in returns]).encode()).hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", default=["0-2"])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--envs", nargs="*", default=None, help="only these env ids (default: every entry)")
    args = parser.parse_args()
    overall = hashlib.sha256()
    for algo, env_id in shipped_entries():
        if args.envs and env_id not in args.envs:
            continue
        per_seed = []
        for seed in parse_seeds(args.seeds):
            run = run_one(algo, env_id, seed, args.episodes, False, str(ALGO_CONFIGS[algo]))
            per_seed.append(returns_hash(run["returns"]))
        entry_hash = hashlib.sha256(" ".join(per_seed).encode()).hexdigest()[:16]
        overall.update(entry_hash.encode())
        print(f"{algo:>14} {env_id:<16} seeds {' '.join(args.seeds)}: {entry_hash}  ({' '.join(per_seed)})", flush=True)
    print(f"all entries: {overall.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
