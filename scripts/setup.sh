#!/usr/bin/env bash
# Create ./.venv (once) and install sb3-qigmn with everything the tests, the zoo launcher and the
# benchmarks need. torch==2.13.0 goes in first: it is the CPU build this machine carries; letting a
# dependency pull an unpinned torch would download a multi-GB CUDA build.
# The install is editable, so source changes need no reinstall: a stamp in .venv holds the sha256 of
# pyproject.toml and this script, and while it matches (and the packages import) nothing is installed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
STAMP=.venv/.sb3-qigmn-setup.sha256
CHECK='import sb3_qigmn, rl_zoo3, torch; print("sb3-qigmn", sb3_qigmn.__version__, "with torch", torch.__version__)'

say() { echo "setup.sh: $*"; }

want="$(sha256sum pyproject.toml scripts/setup.sh)"
if [ ! -x .venv/bin/python ]; then
    why="first time: about 2 minutes"
elif [ ! -f "$STAMP" ]; then
    why="no stamp of a finished install in .venv: up to 2 minutes"
elif [ "$(cat "$STAMP")" != "$want" ]; then
    why="pyproject.toml or scripts/setup.sh changed since the last install"
elif ! versions="$(.venv/bin/python -c "$CHECK" 2>/dev/null)"; then
    why="sb3_qigmn, rl_zoo3 or torch does not import"
else
    say "environment up to date ($versions in .venv); delete $STAMP to force a reinstall"
    exit 0
fi

if [ ! -x .venv/bin/python ]; then
    say "creating .venv with $("$PYTHON" --version 2>&1) ($PYTHON)"
    "$PYTHON" -m venv .venv
fi
rm -f "$STAMP"
say "installing torch==2.13.0 (CPU) and sb3-qigmn[zoo,bench,test] ($why)"
pip=(.venv/bin/python -m pip --quiet --no-input --disable-pip-version-check)
"${pip[@]}" install --upgrade pip
"${pip[@]}" install "torch==2.13.0"
"${pip[@]}" install -e ".[zoo,bench,test]"
if ! versions="$(.venv/bin/python -c "$CHECK")"; then
    say "installed, but \`import sb3_qigmn, rl_zoo3, torch\` fails (traceback above): no stamp written" >&2
    exit 1
fi
echo "$want" >"$STAMP"
say "installed $versions in .venv"
