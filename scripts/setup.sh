#!/usr/bin/env bash
# Create ./.venv (once) and install sb3-qigmn with everything the tests, the zoo launcher and the
# benchmarks need. torch==2.13.0 goes in first: it is the CPU build this machine carries; letting a
# dependency pull an unpinned torch would download a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[zoo,bench,test]"
.venv/bin/python -c "import torch, sb3_qigmn; print('sb3-qigmn', sb3_qigmn.__version__, 'with torch', torch.__version__)"
