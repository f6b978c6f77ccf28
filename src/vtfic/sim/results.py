"""Writing and reading a run's result directory; every file is written atomically.

Layout of ``DIR``: ``scenario.yaml`` (resolved), ``metrics.json``,
``timeseries.parquet`` (``time`` then ``<signal>_<leg>`` columns, SI units, see
`timeseries_columns`; ``timeseries.csv`` instead when asked for), the figure ``overview.png`` when
asked for, and ``manifest.json``.

The manifest is written first with ``status: running`` (before simulating) and
last with ``status: complete`` (or ``failed``, with the ``failure``, when the controller stopped the run;
``stopped``, with the ``stop``, when the hardware's link was lost): resolved scenario and its SHA-256, seed,
package and dependency versions, the code's SHA-256 (`code_sha256`), start and end time, every output file with
its size and SHA-256, and the counters (faults injected, mode changes, guard
trips).  A run killed at any point therefore leaves either a complete,
verifiable directory or one whose manifest says it is not complete;
`load_run` checks all of it and never returns a corrupt run as good.
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import yaml

from ..analysis.metrics import RunMetrics
from ..io import json_hash, sha256, write_atomic, write_json
from ..trajectory import TIMESERIES_CSV, TIMESERIES_PARQUET, Result, timeseries_csv, timeseries_parquet

MANIFEST = "manifest.json"
DEPENDENCIES = ("numpy", "scipy", "pydantic", "pyyaml", "click", "matplotlib", "statsmodels", "pyarrow")


def scenario_hash(scenario_dict: dict) -> str:
    """The SHA-256 of a resolved scenario's canonical JSON (`vtfic.io.json_hash`): the manifest's
    ``scenario_sha256``."""
    return json_hash(scenario_dict)


def versions() -> dict:
    """The versions of Python, vtfic and each of `DEPENDENCIES` (None where one is not installed), for
    the manifest."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("vtfic",) + DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.cache
def code_sha256() -> str:
    """The SHA-256 of the installed vtfic package's files (each relative path, then its bytes, in sorted
    order; compiled caches left out): which code made a result, in every manifest, and what a sweep's
    stored chunks are resumed under, since a version number does not change with each edit.  Computed
    once per process (a few milliseconds)."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix not in {".pyc", ".nbi", ".nbc"}:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()


def utc_now() -> str:
    """The current UTC time, ISO 8601 with milliseconds (manifests)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def start_run(out: Path, scenario_dict: dict) -> dict:
    """Mark ``out`` as a run in progress (before anything is simulated); returns the manifest."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    old = out / MANIFEST
    if old.exists():  # an earlier run's files must not pass as this run's
        old.unlink()
    manifest = {
        "format": 1,
        "status": "running",
        "scenario_sha256": scenario_hash(scenario_dict),
        "seed": scenario_dict.get("seed"),
        "versions": versions(),
        "code_sha256": code_sha256(),
        "started": utc_now(),
        "ended": None,
        "files": {},
        "counters": {},
    }
    write_json(out / MANIFEST, manifest)
    return manifest


def interrupt_run(out: Path, manifest: dict, reason: str) -> None:
    """Mark the run in ``out`` as interrupted before it had results (status ``interrupted``, never read as
    complete)."""
    write_json(
        Path(out) / MANIFEST, {**manifest, "status": "interrupted", "ended": utc_now(), "stop": {"reason": reason}}
    )


def write_run(
    out: Path,
    scenario_dict: dict,
    metrics: RunMetrics,
    result: Result,
    figures: dict[str, bytes],
    manifest: dict | None = None,
    csv: bool = False,
) -> None:
    """Write every output file atomically, then the completed manifest (last); the time series as
    Parquet, or as CSV with ``csv``."""
    out = Path(out)
    manifest = manifest or start_run(out, scenario_dict)
    series = (
        {TIMESERIES_CSV: timeseries_csv(result).encode()} if csv else {TIMESERIES_PARQUET: timeseries_parquet(result)}
    )
    files = {
        "scenario.yaml": yaml.safe_dump(scenario_dict, sort_keys=False, allow_unicode=True).encode(),
        **series,
        "metrics.json": (json.dumps(metrics.to_json(), indent=2) + "\n").encode(),
        **figures,
    }
    for name, data in files.items():
        write_atomic(out / name, data)
    stale = TIMESERIES_PARQUET if csv else TIMESERIES_CSV  # an earlier run's, in the other format
    (out / stale).unlink(missing_ok=True)
    failure, stopped = metrics.controller_failure, metrics.stopped
    status = "failed" if failure is not None else "stopped" if stopped is not None else "complete"
    if failure is not None:  # the run stopped early: the manifest says why, and it never reads as complete
        manifest["failure"] = failure
    if stopped is not None:
        manifest["stop"] = stopped
    manifest.update(
        status=status,
        ended=utc_now(),
        files={name: {"bytes": len(data), "sha256": sha256(data)} for name, data in files.items()},
        counters={
            "faults_injected": metrics.faults_injected,
            "mode_changes": len(metrics.mode_changes),
            "guard_trips": metrics.guard_trips,
            "non_finite_commands": metrics.non_finite_commands,
        },
    )
    write_json(out / MANIFEST, manifest)


class RunError(Exception):
    """A run directory that is incomplete or corrupt."""


@dataclass
class RunRecord:
    """A run directory as `load_run` found it: ``status`` ``complete``, ``incomplete`` or ``corrupt``,
    with the ``reason`` where it is not complete; ``manifest``, ``metrics`` and ``scenario`` as read (empty
    where they could not be, or were not verified)."""

    path: Path
    status: str  # complete | incomplete | corrupt
    reason: str = ""
    manifest: dict = field(default_factory=dict)
    metrics: RunMetrics = field(default_factory=RunMetrics)
    scenario: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run is complete and verified."""
        return self.status == "complete"


def load_run(path: Path) -> RunRecord:
    """Read and verify a run directory (manifest, every checksum); never raises for bad content."""
    path = Path(path)
    try:
        manifest = json.loads((path / MANIFEST).read_text())
    except FileNotFoundError:
        return RunRecord(path, "incomplete", "no manifest.json")
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        return RunRecord(path, "corrupt", f"manifest.json unreadable: {exc}")
    if manifest.get("status") == "failed":
        return RunRecord(path, "incomplete", f"status 'failed': {manifest.get('failure', {}).get('message')}", manifest)
    if manifest.get("status") == "stopped":
        stop = manifest.get("stop", {})
        return RunRecord(
            path, "incomplete", f"status 'stopped' at {stop.get('time_s')} s: {stop.get('reason')}", manifest
        )
    if manifest.get("status") != "complete":
        return RunRecord(path, "incomplete", f"status {manifest.get('status')!r} (the run did not finish)", manifest)
    for name, info in manifest.get("files", {}).items():
        f = path / name
        if not f.exists():
            return RunRecord(path, "corrupt", f"{name} is missing", manifest)
        data = f.read_bytes()
        if len(data) != info.get("bytes") or sha256(data) != info.get("sha256"):
            return RunRecord(path, "corrupt", f"{name} does not match its checksum", manifest)
    try:
        metrics = RunMetrics.model_validate_json((path / "metrics.json").read_bytes())
        scenario = yaml.safe_load((path / "scenario.yaml").read_text())
    except Exception as exc:  # checksums matched, so this is a writer bug: report, do not crash
        return RunRecord(path, "corrupt", f"unreadable after verification: {exc}", manifest)
    if scenario_hash(scenario) != manifest.get("scenario_sha256"):
        return RunRecord(path, "corrupt", "scenario.yaml does not match the manifest's scenario hash", manifest)
    return RunRecord(path, "complete", "", manifest, metrics, scenario)
