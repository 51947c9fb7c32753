#!/usr/bin/env bash
# One command on a fresh machine: set everything up, then run the twin (omnitwin serve:
# Zenoh on tcp/127.0.0.1:7447, the viewer on http://127.0.0.1:8080). Ctrl-C stops it.
# Any arguments are passed to `omnitwin` instead of the default job.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
if [ $# -eq 0 ]; then
    set -- serve
fi
exec .venv/bin/omnitwin "$@"
