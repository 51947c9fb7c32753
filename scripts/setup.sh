#!/usr/bin/env bash
# Set up omnitwin on a fresh machine: Chromium for the browser tests, a virtual environment
# in .venv with the package and its test tools. Safe to run again; it only adds what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup: installing Debian's chromium (browser tests)"
        apt-get update -q >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null
    else
        echo "setup: chromium is missing and this is not root: browser tests will fail (sudo apt-get install chromium)" >&2
    fi
fi

python=""
for candidate in python3.11 python3.12 python3.13 python3; do
    if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
        python="$candidate"
        break
    fi
done
[ -n "$python" ] || { echo "setup: need Python >= 3.11" >&2; exit 1; }

[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test]'
.venv/bin/python -m twin.sim.compiled  # compile the simulator's kernels once, ahead of the first run
echo "setup: done ($(.venv/bin/python --version), omnitwin $(.venv/bin/omnitwin --version | cut -d' ' -f2))"
