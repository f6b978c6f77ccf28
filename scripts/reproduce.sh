#!/usr/bin/env bash
# Main job: set up .venv if needed, then run the paper reproduction; the report lands in results/reproduction/.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup-venv.sh
exec .venv/bin/vtfic reproduce --out "${1:-results/reproduction}" "${@:2}"
