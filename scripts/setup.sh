#!/usr/bin/env bash
# Creates .venv in the project root and installs hetskills into it (editable).
#   bash scripts/setup.sh         runtime only
#   bash scripts/setup.sh --dev   plus the test tools and MuJoCo Warp (for its parity test)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
extra=""
[ "${1:-}" = "--dev" ] && extra="[dev,warp]"
# torch first, pinned: the CPU wheel on this disk; an unpinned resolve could pull a CUDA build.
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".${extra}"
echo "hetskills installed in $root/.venv"
