#!/usr/bin/env bash
# The main job in one command: set up ./.venv, train Q-IGMN on CartPole-v1 with zoo_configs/qigmn.yml
# through the zoo launcher, and print the result. Extra arguments go to `python -m sb3_qigmn`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m sb3_qigmn "$@"
