"""Atomic file writing and content hashes (a leaf module: the standard library only).

Every result file of the project goes through `write_atomic`: a temporary
file in the same folder, flushed, fsynced and renamed over the target, so a
reader (or a run killed at any moment) never sees a half-written file.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import tempfile
from pathlib import Path

_umask: int | None = None


def _process_umask() -> int:
    """The process umask, read once on first use (reading it means setting it; never at import)."""
    global _umask
    if _umask is None:
        _umask = os.umask(0o022)
        os.umask(_umask)
    return _umask


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write via a temporary file in the same folder, flush, fsync, rename: never half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    mode = 0o666 & ~_process_umask()  # mkstemp makes 0600; results are ordinary files
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as fh:
            _on_temporary_open(tmp)
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _on_temporary_open(tmp: str) -> None:
    """Test hook: called once the temporary file is open, before any byte is written.

    ``VTFIC_KILL_ON_WRITE=NAME`` makes the process SIGKILL itself here when the target
    file is NAME, so a test can prove that a kill landed while a result file was being
    written (tests/test_reliability.py).  Unset in normal use: one environment lookup.
    """
    target = os.environ.get("VTFIC_KILL_ON_WRITE")
    if target and Path(tmp).name.startswith(f".{target}."):
        os.kill(os.getpid(), signal.SIGKILL)


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as JSON (indented by 2, keys in their own order, a final newline) via `write_atomic`."""
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def sha256(data: bytes) -> str:
    """The SHA-256 of ``data`` as 64 hexadecimal digits."""
    return hashlib.sha256(data).hexdigest()


def json_hash(obj) -> str:
    """SHA-256 of an object's canonical JSON (sorted keys, no spaces): the scenario hash."""
    return sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode())
