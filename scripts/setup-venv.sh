#!/usr/bin/env bash
# Create .venv (Python >= 3.11) with vtfic and its test and MuJoCo extras at the versions in uv.lock; idempotent.
#
# The installer is uv (pinned below), kept in its own small venv .uv/ so that syncing .venv never removes
# the tool doing it.  `uv sync --frozen` installs exactly what uv.lock says (never resolving anew, so a
# fresh clone gets the versions CI tested) and does nothing when .venv already matches.  After editing the
# dependencies in pyproject.toml, run `.uv/bin/uv lock` and commit uv.lock; .ci/run refuses a stale lock.
set -euo pipefail
cd "$(dirname "$0")/.."
UV_VERSION=0.13.15
PY=${PYTHON:-}
if [ -z "$PY" ]; then
  for cand in python3.11 python3.12 python3.13 python3; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
      PY=$cand; break
    fi
  done
fi
[ -n "$PY" ] || { echo "error: Python >= 3.11 not found (set PYTHON=...)" >&2; exit 1; }
if [ ! -x .uv/bin/uv ] || [ "$(.uv/bin/uv --version | cut -d' ' -f2)" != "$UV_VERSION" ]; then
  rm -rf .uv
  "$PY" -m venv .uv
  # (this machine's pip.conf names local folders that may be absent: pip warns of each, harmlessly)
  .uv/bin/python -m pip install -q --disable-pip-version-check "uv==$UV_VERSION" 2> >(grep -v "^WARNING: Location" >&2)
fi
# a .venv made by pip (before the lock) is synced in place; uv never downloads a Python of its own here
# --compile-bytecode: every package's .pyc written at install (about 15 s once, 0.5 s when up to date), so that no
# process compiles them at start-up where bytecode is not written (PYTHONDONTWRITEBYTECODE, a read-only
# venv): without them `vtfic run` took 3.0 s here, 1.6 s of it compiling sources
UV_PYTHON_DOWNLOADS=never .uv/bin/uv sync --quiet --frozen --compile-bytecode --extra test --extra mujoco --python "$PY"
# and vtfic's own (an editable install, which uv leaves out; a file edited since is compiled afresh, as always)
.venv/bin/python -m compileall -q -j 0 src/vtfic > /dev/null
# compile the numba kernels once (cached on disk; skipped while the kernel sources are unchanged)
.venv/bin/python -m vtfic.warm .venv/.vtfic-kernels
