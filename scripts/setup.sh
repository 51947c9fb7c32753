#!/usr/bin/env bash
# Set up omnitwin on a fresh machine: Chromium for the browser tests, a virtual environment
# in .venv with the package, its test tools and MuJoCo (the bench's comparison). Safe to run again: when pyproject.toml and the
# Python are what they were at the last install, it does nothing and says nothing (the package
# is installed in editable mode, so edited sources need no reinstall).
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

stamp=.venv/.omnitwin-installed
want="$(sha256sum pyproject.toml | cut -d' ' -f1) $("$python" --version 2>&1)"
if [ -x .venv/bin/python ] && [ -x .venv/bin/omnitwin ] && [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
    exit 0  # installed, and nothing it was installed from has changed
fi
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test,bench]'
.venv/bin/python -m twin.sim.compiled  # compile the simulator's kernels once, ahead of the first run
echo "$want" > "$stamp"
echo "setup: done ($(.venv/bin/python --version), omnitwin $(.venv/bin/omnitwin --version | cut -d' ' -f2))"
