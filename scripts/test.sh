#!/usr/bin/env bash
# Test suite: set up .venv if needed, then run pytest (exit code non-zero on any failure).
# By default the quick suite (under 3 minutes on 2 cores): the tests marked `slow` are left out;
# `./scripts/test.sh -m slow` runs those alone (the last -m wins), `-m ""` everything.  CI (.ci/run) runs both.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup-venv.sh
# the kernels only the tests use (vtfic.warm --tests): compiled here once, not inside the suite's time
.venv/bin/python -m vtfic.warm --tests .venv/.vtfic-kernels-tests
exec .venv/bin/python -m pytest -m "not slow" "$@"
