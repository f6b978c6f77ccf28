"""The layout of a reproduction's ``results.json`` (`Reproduction`): its schema version, the run's
``meta``, one typed table per experiment under the experiment's results key, the claims' verdicts and the
fault-free mode changes.

``schema_version`` is `SCHEMA_VERSION`.  A file without one was written before the version existed,
in the same layout (version 1).  A file from a newer layout is refused with one line that says so
(`load`), never half-read.
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import ValidationError

from ...validation import ConfigError
from ..verdict import Verdict
from . import Table
from .faults import Faults, Redundancy
from .hexapod import MuddyRoad, MultiSlope, SingleSlope
from .leaderboard import Leaderboard
from .mujoco import MujocoBackend
from .preview import PreviewResults
from .single_leg import FcacComparison, LiteralFailure, SlopeTable, StabilityTable

#: the layout version `Reproduction` reads and writes
SCHEMA_VERSION = 1

#: a six-leg experiment's results key on the reduced robot → its key on MuJoCo
MUJOCO_KEYS = {
    "hexapod_single_slope": "mujoco_single_slope",
    "hexapod_muddy_road": "mujoco_muddy_road",
    "hexapod_multi_slope": "mujoco_multi_slope",
    "redundancy": "mujoco_redundancy",
    "preview": "mujoco_preview",
}


class Meta(Table):
    """How the reproduction ran: the ``command``, vtfic's ``version``, whether ``fast``, the wall time
    ``wall_s`` [s] and each experiment's (``experiment_wall_s``, label → s), the ``python`` version and the
    ``machine``."""

    command: str = "reproduce"
    version: str | None = None
    fast: bool = False
    wall_s: float = 0.0
    experiment_wall_s: dict[str, float] = {}
    python: str | None = None
    machine: str | None = None


class Reproduction(Table):
    """A reproduction's results: an experiment's table is None where that experiment did not run.

    The six-leg experiments have one table per plant (``hexapod_…`` on the reduced robot, ``mujoco_…`` on
    MuJoCo); ``claims`` are judged on the reduced robot's tables and ``mujoco_claims`` on MuJoCo's
    (`on_mujoco`); ``false_mode_changes`` counts, per preset, the mode changes of the fault-free runs
    (0 expected)."""

    schema_version: int = SCHEMA_VERSION
    meta: Meta = Meta()
    hexapod_single_slope: SingleSlope | None = None
    mujoco_single_slope: SingleSlope | None = None
    hexapod_muddy_road: MuddyRoad | None = None
    mujoco_muddy_road: MuddyRoad | None = None
    hexapod_multi_slope: MultiSlope | None = None
    mujoco_multi_slope: MultiSlope | None = None
    literal_failure: LiteralFailure | None = None
    slope_table: SlopeTable | None = None
    fcac: FcacComparison | None = None
    faults: Faults | None = None
    leaderboard: Leaderboard | None = None
    redundancy: Redundancy | None = None
    mujoco_redundancy: Redundancy | None = None
    preview: PreviewResults | None = None
    mujoco_preview: PreviewResults | None = None
    mujoco_backend: MujocoBackend | None = None
    stability: StabilityTable | None = None
    claims: list[Verdict] | None = None
    mujoco_claims: list[Verdict] | None = None
    false_mode_changes: dict[str, int] | None = None
    mujoco_false_mode_changes: dict[str, int] | None = None

    def on_mujoco(self) -> Reproduction:
        """The MuJoCo tables under the reduced robot's keys (and nothing else), so that the same claim rules
        judge them."""
        return Reproduction(**{key: getattr(self, mj) for key, mj in MUJOCO_KEYS.items()})

    def to_json(self) -> dict:
        """The JSON of ``results.json``: ``schema_version``, ``meta``, then every table that ran (an absent
        experiment has no key), each as its own `Table.to_json` gives it."""
        out: dict = {"schema_version": self.schema_version, "meta": self.meta.to_json()}
        for name in type(self).model_fields:
            value = getattr(self, name)
            if name in out or value is None:
                continue
            if isinstance(value, Table):
                out[name] = value.to_json()
            elif name in ("claims", "mujoco_claims"):
                out[name] = [v.to_dict() for v in value]
            else:
                out[name] = value
        return out


def load(path: Path) -> Reproduction:
    """Read and check a reproduction's ``results.json``; a file that is not one, or not of this layout, is
    refused with one line (`ConfigError`) naming the file and what is wrong."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--from = {str(path)!r}: not a readable results.json ({exc})") from None
    if not isinstance(data, dict) or "meta" not in data:
        raise ConfigError(f"--from = {str(path)!r}: not a reproduction's results.json (no 'meta' key)")
    version = data.get("schema_version", 1)
    if version != SCHEMA_VERSION:
        raise ConfigError(
            f"--from = {str(path)!r}: results.json schema_version = {version!r}; this vtfic reads version "
            f"{SCHEMA_VERSION} only (rerun `vtfic reproduce` with this version)"
        )
    try:
        return Reproduction.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(
            f"--from = {str(path)!r}: results.json does not match schema version {SCHEMA_VERSION}: {where}: "
            f"{first['msg']} ({exc.error_count()} problem(s))"
        ) from None
