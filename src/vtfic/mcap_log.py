"""``--mcap FILE``: a run as one MCAP file that Foxglove, Lichtblick and PlotJuggler read (foxglove-sdk).

Channels (``docs/hardware.md`` lists them with their schemas):

* ``/legs/<LEG>`` (JSON, schema ``vtfic.Leg``): F^e, F^d, F^df, F^di, the disturbance estimate F^dis,
  θ̂, the mode, and the commanded velocity and position; one message per control period;
* ``/body`` (JSON, ``vtfic.Body``): roll and pitch [deg], height [m]; one per period;
* ``/tf`` (``foxglove.FrameTransforms``): world → body → ``foot_<LEG>``; one per period;
* ``/scene`` (``foxglove.SceneUpdate``): the terrain under each track and the robot's body and wheels,
  once (the robot's parts are attached to its frames);
* ``/timing`` (JSON, ``vtfic.Timing``): the run's counters, and the timing and link blocks of a hardware
  run; once, at the end;
* ``/log`` (``foxglove.Log``): the start, every mode change with its reason, the end.

Metadata record ``vtfic``: the resolved scenario (YAML), its SHA-256, the seed and the version.

The caller only appends to a queue; a writer thread encodes and writes, so a loop that logs as it runs
pays for a queue put.  The file is written beside its final name and renamed when complete, so a
killed run never leaves a half-written file under the name asked for.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
from pathlib import Path
from typing import Optional

import numpy as np

LEG_SCHEMA = {"type": "object", "title": "vtfic.Leg", "properties": {
    k: {"type": "number"} for k in ("F_e", "F_d", "F_df", "F_di", "F_dis", "theta_hat", "mode", "cmd_velocity",
                                     "cmd_position")}}
BODY_SCHEMA = {"type": "object", "title": "vtfic.Body",
               "properties": {k: {"type": "number"} for k in ("roll_deg", "pitch_deg", "height_m")}}
TIMING_SCHEMA = {"type": "object", "title": "vtfic.Timing"}
LEG_FIELDS = ("F_e", "F_d", "F_df", "F_di", "F_dis", "theta_hat", "mode", "cmd_velocity", "cmd_position")


def _quaternion(roll: float, pitch: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by roll about x, then pitch about y (the body's attitude)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return sr * cp, cr * sp, -sr * sp, cr * cp


class McapLog:
    """An MCAP file fed through a queue (see the module docstring)."""

    def __init__(self, path: Path, leg_names: tuple[str, ...]):
        import foxglove
        from foxglove import channels
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
        self.legs = leg_names
        self.ctx = foxglove.Context()
        self.writer = foxglove.open_mcap(str(self.tmp), context=self.ctx, allow_overwrite=True)

        def json_channel(topic, schema):
            return foxglove.Channel(topic, schema=foxglove.Schema(name=schema["title"], encoding="jsonschema",
                                                                  data=json.dumps(schema).encode()),
                                    message_encoding="json", context=self.ctx)
        self.leg_channels = {leg: json_channel(f"/legs/{leg}", LEG_SCHEMA) for leg in leg_names}
        self.body = json_channel("/body", BODY_SCHEMA)
        self.timing = json_channel("/timing", TIMING_SCHEMA)
        self.tf = channels.FrameTransformsChannel("/tf", context=self.ctx)
        self.scene = channels.SceneUpdateChannel("/scene", context=self.ctx)
        self.log_channel = channels.LogChannel("/log", context=self.ctx)
        self.queue: queue.Queue = queue.Queue()
        self.error: Optional[BaseException] = None
        self.thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self.thread.start()

    # -- what a loop calls (a queue put each) ----------------------------------------------------------------
    def append(self, kind: str, ns: int, payload) -> None:
        self.queue.put((kind, ns, payload))

    def close(self, metadata: dict) -> Path:
        """Finish the file (the writer thread drains the queue first) and give it its name."""
        self.queue.put(None)
        self.thread.join()
        self.writer.write_metadata("vtfic", {k: str(v) for k, v in metadata.items()})
        self.writer.close()
        if self.error is not None:
            self.tmp.unlink(missing_ok=True)
            raise self.error
        os.replace(self.tmp, self.path)
        return self.path

    # -- the writer thread ----------------------------------------------------------------------------------
    def _drain(self) -> None:
        from foxglove import messages as fm
        while True:
            item = self.queue.get()
            if item is None:
                return
            kind, ns, payload = item
            try:
                if kind == "period":
                    for leg, row in payload["legs"].items():
                        self.leg_channels[leg].log(row, log_time=ns)
                    self.body.log(payload["body"], log_time=ns)
                    self.tf.log(fm.FrameTransforms(transforms=[self._transform(*t) for t in payload["tf"]]),
                                log_time=ns)
                elif kind == "log":
                    level, text = payload
                    self.log_channel.log(fm.Log(level=getattr(fm.LogLevel, level), message=text, name="vtfic",
                                                timestamp=fm.Timestamp(sec=ns // 10**9, nsec=ns % 10**9)),
                                         log_time=ns)
                elif kind == "scene":
                    self.scene.log(payload, log_time=ns)
                elif kind == "timing":
                    self.timing.log(payload, log_time=ns)
            except BaseException as exc:   # reported by close(); the queue goes on draining
                self.error = self.error or exc

    @staticmethod
    def _transform(parent: str, child: str, xyz, quat):
        from foxglove import messages as fm
        return fm.FrameTransform(parent_frame_id=parent, child_frame_id=child,
                                 translation=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                                 rotation=fm.Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3]))


def _scene(result, px, py, decimate: int):
    """The terrain under each track (lines in the world frame) and the robot (a body box, a wheel per foot)."""
    from foxglove import messages as fm
    entities = []
    for i, leg in enumerate(result.leg_names):
        x = result.signals["foot_x"][::decimate, i]
        h = result.signals["terrain_height"][::decimate, i]
        points = [fm.Point3(x=float(a), y=float(py[i]), z=float(b)) for a, b in zip(x, h)]
        entities.append(fm.SceneEntity(frame_id="world", id=f"terrain_{leg}", lines=[fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip, thickness=0.02, points=points,
            color=fm.Color(r=0.4, g=0.3, b=0.2, a=1.0))]))
        entities.append(fm.SceneEntity(frame_id=f"foot_{leg}", id=f"wheel_{leg}", spheres=[fm.SpherePrimitive(
            size=fm.Vector3(x=0.4, y=0.1, z=0.4), color=fm.Color(r=0.1, g=0.1, b=0.1, a=1.0))]))
    span = 2 * max(np.max(np.abs(px)), 0.3)
    width = 2 * max(np.max(np.abs(py)), 0.3)
    entities.append(fm.SceneEntity(frame_id="body", id="body", cubes=[fm.CubePrimitive(
        size=fm.Vector3(x=float(span), y=float(width), z=0.15), color=fm.Color(r=0.2, g=0.4, b=0.8, a=0.8))]))
    return fm.SceneUpdate(entities=entities)


def write_run(path: Path, result, scenario, metrics: dict, px, py) -> Path:
    """One finished run as an MCAP file at ``path`` (see the module docstring)."""
    from . import __version__
    from .io import json_hash
    import yaml
    log = McapLog(path, tuple(result.leg_names))
    t = result.time
    ns = [int(round(v * 1e9)) for v in t]
    log.append("log", ns[0], ("Info", f"{scenario.name} / {scenario.control.preset} at {scenario.speed:g} m/s"))
    log.append("scene", ns[0], _scene(result, px, py, max(1, len(t) // 2000)))
    body = result.body
    z = body.get("body_height", np.zeros(len(t)))
    roll = body.get("roll", np.zeros(len(t)))
    pitch = body.get("pitch", np.zeros(len(t)))
    sig = result.signals
    xb = np.mean(sig["foot_x"] - np.asarray(px)[None, :], axis=1)
    for k in range(len(t)):
        legs = {leg: {f: float(sig[f][k, i]) for f in LEG_FIELDS} for i, leg in enumerate(result.leg_names)}
        q = _quaternion(float(roll[k]), float(pitch[k]))
        tf = [("world", "body", (xb[k], 0.0, z[k]), q)]
        tf += [("body", f"foot_{leg}", (px[i], py[i], sig["foot_height"][k, i] - z[k]), (0.0, 0.0, 0.0, 1.0))
               for i, leg in enumerate(result.leg_names)]
        log.append("period", ns[k], {"legs": legs, "tf": tf, "body": {
            "roll_deg": math.degrees(float(roll[k])), "pitch_deg": math.degrees(float(pitch[k])),
            "height_m": float(z[k])}})
    for change in result.counters.get("mode_changes", []):
        log.append("log", int(round(change["time"] * 1e9)),
                   ("Warning", f"{change['leg']}: {change['from']} → {change['to']} ({change['reason']})"))
    summary = {k: v for k, v in result.counters.items() if k not in ("mode_changes", "guard_log")}
    for key in ("timing", "link", "stopped_at_s"):
        if key in metrics:
            summary[key] = metrics[key]
    log.append("timing", ns[-1], json.loads(json.dumps(summary, default=float)))
    log.append("log", ns[-1], ("Info", "run complete"))
    data = scenario.model_dump(mode="json")
    return log.close({"scenario": yaml.safe_dump(data, sort_keys=False), "scenario_sha256": json_hash(data),
                      "seed": scenario.seed, "version": __version__})
