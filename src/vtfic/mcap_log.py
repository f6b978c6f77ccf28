"""Logs that Foxglove, Lichtblick and PlotJuggler read: ``--mcap FILE`` and ``--foxglove`` (foxglove-sdk).

Channels (``docs/hardware.md`` lists them with their schemas):

* ``/legs/<LEG>`` (JSON, schema ``vtfic.Leg``): F^e, F^d, F^df, F^di, the disturbance estimate F^dis,
  θ̂, the mode, and the commanded velocity and position; one message per control period;
* ``/body`` (JSON, ``vtfic.Body``): roll and pitch [deg], height [m]; one per period;
* ``/tf`` (``foxglove.FrameTransforms``): world → body → ``foot_<LEG>``; one per period;
* ``/scene`` (``foxglove.SceneUpdate``): the terrain under each track (sampled from the scenario's
  terrain over the run) and the robot's body and wheels, once (the robot's parts hang on its frames);
* ``/timing`` (JSON, ``vtfic.Timing``): the run's counters, and the timing and link (or CAN) blocks of
  a hardware run; once, at the end;
* ``/log`` (``foxglove.Log``): the start, every mode change with its reason, the end.

Metadata record ``vtfic``: the resolved scenario (YAML), its SHA-256, the seed and the version.

`LiveLog` is the runner's observer (``simulate(…, observer=…)``): the trajectory's arrays live in
shared memory, the loop writes its row as always and then stores the row count in a shared counter; a
writer process reads the new rows, encodes and writes (a file, a live WebSocket server on 127.0.0.1, or
both: one foxglove context feeds them).  The loop shares neither a thread nor the interpreter lock
with it, and pays one integer store per period.  The file is written beside its final name and renamed when
complete, so a killed run never leaves a half-written file under the name asked for.
`write_run` replays a finished run through the same logger (the compiled loops have no observer).
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
import multiprocessing as mp
import os
import tempfile
import time as _time
from pathlib import Path
from typing import cast

import numpy as np
import yaml

from . import __version__
from .analysis.metrics import RunMetrics
from .interfaces import leg_positions
from .io import json_hash
from .sim.scenario import Scenario, resolve
from .terrain.field import LegSampler
from .validation import validated

LEG_SCHEMA = {
    "type": "object",
    "title": "vtfic.Leg",
    "properties": {
        k: {"type": "number"}
        for k in ("F_e", "F_d", "F_df", "F_di", "F_dis", "theta_hat", "mode", "cmd_velocity", "cmd_position")
    },
}
BODY_SCHEMA = {
    "type": "object",
    "title": "vtfic.Body",
    "properties": {k: {"type": "number"} for k in ("roll_deg", "pitch_deg", "height_m")},
}
TIMING_SCHEMA = {"type": "object", "title": "vtfic.Timing"}
LEG_FIELDS = ("F_e", "F_d", "F_df", "F_di", "F_dis", "theta_hat", "mode", "cmd_velocity", "cmd_position")


def _quaternion(roll: float, pitch: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by roll about x, then pitch about y (the body's attitude)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return sr * cp, cr * sp, -sr * sp, cr * cp


#: the per-leg signals the writer reads
ROW_LEG = (*LEG_FIELDS, "foot_x", "foot_height")


def _shared(shape: tuple[int, ...], dtype=np.float64) -> tuple[np.ndarray, str]:
    """An array in a file-backed shared mapping (in /dev/shm where it exists) and the file's path.  The
    array keeps its mapping alive however long it lives, after the file is unlinked too."""
    folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
    fd, path = tempfile.mkstemp(prefix="vtfic-log-", dir=folder)
    size = max(8, np.dtype(dtype).itemsize * int(np.prod(shape)))
    try:
        os.ftruncate(fd, size)
        mapping = mmap.mmap(fd, size)
    finally:
        os.close(fd)
    return np.frombuffer(mapping, dtype=dtype, count=int(np.prod(shape))).reshape(shape), path


def _attach(path: str, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    with open(path, "r+b") as fh:
        mapping = mmap.mmap(fh.fileno(), 0)
    return np.frombuffer(mapping, dtype=dtype, count=int(np.prod(shape))).reshape(shape)


class LiveLog:
    """A run's log while it runs (see the module docstring).

    ``path``: the MCAP file (or None); ``serve_port``: a Foxglove WebSocket server on 127.0.0.1 at that
    port (0: any free one; ``port`` tells which), or None.  ``resolved``: the run's resolved scenario
    (the terrain for the scene, the legs' positions).  ``pace``: hold each period until its time on the
    clock, so a simulation runs at real time and can be watched (never for hardware: it has its own clock).

    The writer is another process (spawned: it shares no lock, thread or interpreter with the loop).  The
    runner's arrays live in shared memory (``allocate``), and ``period(k)`` only stores k + 1 in a shared
    counter: the loop's whole cost of logging.  The writer polls the counter every millisecond and
    turns each new row into messages; it may lag behind a fast simulation, never losing a row."""

    POLL = 1e-3  # [s] the writer's look at the counter

    def __init__(self, resolved, path: Path | None = None, serve_port: int | None = None, pace: bool = False):
        if path is None and serve_port is None:
            raise ValueError("a LiveLog needs a file, a server port, or both")
        self.path = None if path is None else Path(path)
        self.pace = pace
        self._clock: tuple[float, np.ndarray] | None = None
        self._blocks: dict = {}  # name → (file of its shared mapping, shape)
        self._counter, counter_path = _shared((1,), np.int64)
        self._files = [counter_path]
        self._counter[0] = 0
        ctx = mp.get_context("spawn")
        self._pipe, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_writer_main,
            name="vtfic-log-writer",
            daemon=True,
            args=(
                child,
                counter_path,
                resolved.scenario.model_dump(mode="json"),
                None if self.path is None else str(self.path),
                serve_port,
                self.POLL,
            ),
        )
        self.proc.start()
        child.close()
        kind, value = self._pipe.recv()  # the writer is ready: its server's port, or why it failed
        if kind == "error":
            self.proc.join(5)
            self._release()
            raise RuntimeError(f"the log writer failed to start: {value}")
        self.port = value

    # -- what the runner calls --------------------------------------------------------------------------------
    def allocate(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """An array of the trajectory in shared memory, which the writer reads row by row."""
        array, path = _shared(tuple(shape))
        self._files.append(path)
        self._blocks[name] = (path, tuple(shape))
        return array

    def start(self, time, log: dict, body: dict, leg_names: tuple[str, ...]) -> None:
        """The runner's arrays (from `allocate`), before its first period."""
        names = {"time": "time", **{f"leg:{f}": f for f in ROW_LEG}, **{f"body:{b}": b for b in body}}
        missing = sorted(n for n in names.values() if n not in self._blocks)
        if missing:
            raise ValueError(f"LiveLog.start: the arrays {missing} were not made by LiveLog.allocate")
        blocks = {key: self._blocks[name] for key, name in names.items()}
        self._pipe.send(("start", tuple(leg_names), blocks))
        if self.pace:
            self._clock = (_time.monotonic(), time)

    def period(self, k: int) -> None:
        """Row ``k`` is complete (and, paced, wait for its time on the clock)."""
        self._counter[0] = k + 1
        if self._clock is not None:
            t0, times = self._clock
            _time.sleep(max(0.0, t0 + float(times[k]) - _time.monotonic()))

    def finish(self, result, metrics: RunMetrics) -> Path | None:
        """Mode changes, counters and the end; then the file gets its name.  Returns the file's path."""
        end = int(round(float(result.time[-1]) * 1e9)) if len(result.time) else 0
        for change in result.counters.get("mode_changes", []):
            self._pipe.send(
                (
                    "log",
                    int(round(change["time"] * 1e9)),
                    ("Warning", f"{change['leg']}: {change['from']} → {change['to']} ({change['reason']})"),
                )
            )
        summary = {k: v for k, v in result.counters.items() if k not in ("mode_changes", "guard_log")}
        hardware = metrics.to_json()  # the blocks a hardware run has, as metrics.json holds them
        for key in ("timing", "link", "can", "stopped_at_s"):
            if key in hardware:
                summary[key] = hardware[key]
        self._pipe.send(("timing", end, json.loads(json.dumps(summary, default=float))))
        self._pipe.send(("log", end, ("Info", "run complete")))
        return self.close()

    def close(self) -> Path | None:
        """Let the writer catch up, finish (metadata, rename) and stop; re-raise what it failed with."""
        try:
            self._pipe.send(("close",))
            kind, value = self._pipe.recv()
        finally:
            self.proc.join(30)
            self._pipe.close()
            self._release()
        if kind == "error":
            raise RuntimeError(f"the log writer failed: {value}")
        return None if value is None else Path(value)

    def _release(self) -> None:
        """Unlink the mappings' files; the arrays stay valid (a run's result is made of them)."""
        for path in self._files:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
        self._files = []


def _writer_main(
    pipe, counter_name: str, scenario: dict, path: str | None, serve_port: int | None, poll: float
) -> None:
    """The writer process: channels on one foxglove context (file and/or live server); rows from the
    shared arrays up to the shared counter, events and the close from the pipe."""
    try:
        writer = _Writer(scenario, path, serve_port)
        counter = _attach(counter_name, (1,), np.int64)
    except BaseException as exc:
        pipe.send(("error", repr(exc)))
        return
    pipe.send(("ready", writer.port))
    error, done = None, 0
    try:
        while True:
            if writer.arrays is not None:
                ready = int(counter[0])
                for k in range(done, ready):
                    try:
                        writer.period(k)
                    except BaseException as exc:  # reported at close; the rows go on
                        error = error or exc
                done = ready
            try:
                if not pipe.poll(poll):
                    continue
                message = pipe.recv()
            except EOFError:  # the run's process is gone without closing: no file under the name asked for
                writer.abandon()
                return
            kind, *payload = message
            if kind == "close":
                if writer.arrays is not None:
                    for k in range(done, int(counter[0])):
                        writer.period(k)
                break
            if kind == "start":
                legs, blocks = payload
                writer.attach(legs, {key: _attach(name, shape) for key, (name, shape) in blocks.items()})
                continue
            try:
                writer.event(kind, *payload)
            except BaseException as exc:
                error = error or exc
        try:
            result = writer.close()
        except BaseException as exc:
            error = error or exc
        pipe.send(("error", repr(error)) if error is not None else ("done", result))
    finally:
        writer.arrays = None


class _Writer:
    """The writer process's side: builds and logs each message."""

    def __init__(self, scenario: dict, path: str | None, serve_port: int | None):
        import foxglove
        from foxglove import channels

        self.scenario = validated(Scenario, scenario)
        self.resolved = resolve(self.scenario)
        self.px, self.py = (np.asarray(a) for a in leg_positions(self.scenario.plant.spacing))
        self.path = None if path is None else Path(path)
        self.ctx = foxglove.Context()
        self.writer = self.server = None
        if self.path is not None:
            self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
            self.writer = foxglove.open_mcap(str(self.tmp), context=self.ctx, allow_overwrite=True)
        if serve_port is not None:
            self.server = foxglove.start_server(name="vtfic", host="127.0.0.1", port=serve_port, context=self.ctx)
        self.port = None if self.server is None else self.server.port

        def json_channel(topic, schema):
            return foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()),
                message_encoding="json",
                context=self.ctx,
            )

        self.json_channel = json_channel
        self.body = json_channel("/body", BODY_SCHEMA)
        self.timing = json_channel("/timing", TIMING_SCHEMA)
        self.tf = channels.FrameTransformsChannel("/tf", context=self.ctx)
        self.scene = channels.SceneUpdateChannel("/scene", context=self.ctx)
        self.log_channel = channels.LogChannel("/log", context=self.ctx)
        self.legs: tuple[str, ...] = ()
        self.leg_channels: dict = {}
        self.arrays: dict | None = None

    def attach(self, legs: tuple[str, ...], views: dict) -> None:
        """The shared arrays (``time``, ``leg:<signal>``, ``body:<name>``): the scene and the start."""
        self.legs, self.arrays = legs, views
        self.leg_channels = {leg: self.json_channel(f"/legs/{leg}", LEG_SCHEMA) for leg in legs}
        sc = self.scenario
        self._log_text(0, "Info", f"{sc.name} / {sc.control.preset} at {sc.speed:g} m/s")
        self.scene.log(_scene(self.resolved, legs, self.px, self.py), log_time=0)

    def event(self, kind: str, *args) -> None:
        if kind == "log":
            ns, (level, text) = args
            self._log_text(ns, level, text)
        elif kind == "timing":
            ns, payload = args
            self.timing.log(payload, log_time=ns)

    def _log_text(self, ns: int, level: str, text: str) -> None:
        from foxglove import messages as fm

        self.log_channel.log(
            fm.Log(
                level=getattr(fm.LogLevel, level),
                message=text,
                name="vtfic",
                timestamp=fm.Timestamp(sec=ns // 10**9, nsec=ns % 10**9),
            ),
            log_time=ns,
        )

    def period(self, k: int) -> None:
        """Row ``k`` of the shared arrays as this period's messages."""
        from foxglove import messages as fm

        a = cast(dict, self.arrays)  # _writer_main calls period only once attached (arrays not None)
        ns = int(round(float(a["time"][k]) * 1e9))
        roll = float(a["body:roll"][k]) if "body:roll" in a else 0.0
        pitch = float(a["body:pitch"][k]) if "body:pitch" in a else 0.0
        z = float(a["body:body_height"][k]) if "body:body_height" in a else 0.0
        rows = {f: a[f"leg:{f}"][k] for f in ROW_LEG}
        for i, leg in enumerate(self.legs):
            self.leg_channels[leg].log({f: float(rows[f][i]) for f in LEG_FIELDS}, log_time=ns)
        self.body.log({"roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch), "height_m": z}, log_time=ns)
        n = len(self.legs)
        xb = float(np.mean(rows["foot_x"] - self.px[:n]))
        transforms = [_transform("world", "body", (xb, 0.0, z), _quaternion(roll, pitch))]
        transforms += [
            _transform(
                "body", f"foot_{leg}", (self.px[i], self.py[i], rows["foot_height"][i] - z), (0.0, 0.0, 0.0, 1.0)
            )
            for i, leg in enumerate(self.legs)
        ]
        self.tf.log(fm.FrameTransforms(transforms=transforms), log_time=ns)

    def abandon(self) -> None:
        if self.server is not None:
            self.server.stop()
        if self.writer is not None:
            self.writer.close()
            self.tmp.unlink(missing_ok=True)

    def close(self) -> str | None:
        if self.server is not None:
            self.server.stop()
        if self.writer is None:
            return None
        data = self.scenario.model_dump(mode="json")
        self.writer.write_metadata(
            "vtfic",
            {
                "scenario": yaml.safe_dump(data, sort_keys=False),
                "scenario_sha256": json_hash(data),
                "seed": str(self.scenario.seed),
                "version": __version__,
            },
        )
        self.writer.close()
        os.replace(self.tmp, cast(Path, self.path))  # a writer (checked above) is opened only with a path
        return str(self.path)


def _transform(parent: str, child: str, xyz, quat):
    from foxglove import messages as fm

    return fm.FrameTransform(
        parent_frame_id=parent,
        child_frame_id=child,
        translation=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        rotation=fm.Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
    )


def _scene(resolved, legs, px, py, points: int = 1500):
    """The terrain under each track over the run (lines in the world frame, sampled from the scenario's
    terrain) and the robot (a body box, a wheel per foot)."""
    from foxglove import messages as fm

    x0, x1 = resolved.x_range
    sampler = LegSampler(resolved.terrain, np.asarray(py[: len(legs)]))
    entities = []
    xs = np.linspace(x0 + float(np.min(px)) - 0.5, x1 + float(np.max(px)) + 0.5, points)
    heights = np.array([sampler.sample(x + np.zeros(len(legs)))[0] for x in xs])  # (points, legs)
    for i, leg in enumerate(legs):
        line = [fm.Point3(x=float(x), y=float(py[i]), z=float(h)) for x, h in zip(xs, heights[:, i])]
        entities.append(
            fm.SceneEntity(
                frame_id="world",
                id=f"terrain_{leg}",
                lines=[
                    fm.LinePrimitive(
                        type=fm.LinePrimitiveLineType.LineStrip,
                        thickness=0.02,
                        points=line,
                        color=fm.Color(r=0.4, g=0.3, b=0.2, a=1.0),
                    )
                ],
            )
        )
        entities.append(
            fm.SceneEntity(
                frame_id=f"foot_{leg}",
                id=f"wheel_{leg}",
                spheres=[
                    fm.SpherePrimitive(size=fm.Vector3(x=0.4, y=0.1, z=0.4), color=fm.Color(r=0.1, g=0.1, b=0.1, a=1.0))
                ],
            )
        )
    span = 2 * max(float(np.max(np.abs(px))), 0.3)
    width = 2 * max(float(np.max(np.abs(py))), 0.3)
    entities.append(
        fm.SceneEntity(
            frame_id="body",
            id="body",
            cubes=[
                fm.CubePrimitive(size=fm.Vector3(x=span, y=width, z=0.15), color=fm.Color(r=0.2, g=0.4, b=0.8, a=0.8))
            ],
        )
    )
    return fm.SceneUpdate(entities=entities)


def write_run(path: Path, run) -> Path:
    """A finished run (``vtfic.sim.api.Run``) as an MCAP file at ``path``: its rows replayed through
    `LiveLog`."""
    result = run.result
    log = LiveLog(run.resolved, path)
    time = log.allocate("time", result.time.shape)
    time[:] = result.time
    signals = {}
    for f in ROW_LEG:
        signals[f] = log.allocate(f, result.signals[f].shape)
        signals[f][:] = result.signals[f]
    body = {}
    for b, values in result.body.items():
        body[b] = log.allocate(b, values.shape)
        body[b][:] = values
    log.start(time, signals, body, result.leg_names)
    log.period(len(time) - 1)
    return cast(Path, log.finish(result, run.metrics))  # a LiveLog with a file: finish returns its path
