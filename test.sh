#!/usr/bin/env bash
# The tests, from a fresh clone: set up, then pytest (real robosuite, real rendering; a few minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
exec .venv/bin/python -m pytest -q "$@"
