#!/usr/bin/env bash
# The main job in one command: set up ./.venv, train on CartPole-v1 (by default) with the project algorithm
# whose packaged config has an entry for the env (qigmn.yml, or igmn_planner.yml for MountainCar-v0)
# through the zoo launcher, and print the result. Extra arguments go to `python -m sb3_qigmn`
# (`bash scripts/main.sh --help` lists them).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m sb3_qigmn "$@"
