#!/usr/bin/env bash
# The test command: set up ./.venv, then run the test suite (the slow learning test included when it
# fits: see tests/test_learning.py). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q -p no:cacheprovider "$@"
