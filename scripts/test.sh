#!/usr/bin/env bash
# Test suite: set up .venv if needed, then run pytest (exit code non-zero on any failure).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup-venv.sh
exec .venv/bin/python -m pytest "$@"
