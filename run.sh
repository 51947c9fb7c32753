#!/usr/bin/env bash
# One command on a fresh machine: set everything up, then run the twin.
# Any arguments are passed to `omnitwin` instead of the default job.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
if [ $# -eq 0 ]; then
    set -- reproduce --out out/reproduce
fi
exec .venv/bin/omnitwin "$@"
