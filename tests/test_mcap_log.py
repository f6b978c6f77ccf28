"""`vtfic run --mcap FILE`: read back with the mcap reader; schemas, channels and message counts as
documented (one message per control period on the per-period channels)."""

import json

import numpy as np

import pytest
from click.testing import CliRunner

from vtfic.cli import main
from vtfic.trajectory import read_timeseries

mcap_reader = pytest.importorskip("mcap.reader", reason="mcap is not installed (pip install 'vtfic[hw]')")
pytest.importorskip("foxglove", reason="foxglove-sdk is not installed (pip install 'vtfic[hw]')")

PER_PERIOD = {"/legs/LF": "vtfic.Leg", "/legs/LM": "vtfic.Leg", "/legs/LH": "vtfic.Leg", "/legs/RH": "vtfic.Leg",
              "/legs/RM": "vtfic.Leg", "/legs/RF": "vtfic.Leg", "/body": "vtfic.Body",
              "/tf": "foxglove.FrameTransforms"}
ONCE = {"/scene": "foxglove.SceneUpdate", "/timing": "vtfic.Timing"}


@pytest.mark.slow
def test_a_run_as_mcap_has_the_documented_channels_and_one_message_per_period(tmp_path):
    path = tmp_path / "run.mcap"
    r = CliRunner().invoke(main, ["run", "single-slope", "--plant", "hexapod", "--set", "run.x_end=0.5",
                                  "--out", str(tmp_path / "run"), "--mcap", str(path), "--quiet"])
    assert r.exit_code == 0, r.output
    periods = len(read_timeseries(tmp_path / "run")["time"])
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[k].topic: n for k, n in summary.statistics.channel_message_counts.items()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert topics == {**PER_PERIOD, **ONCE, "/log": "foxglove.Log"}
    assert all(counts[t] == periods for t in PER_PERIOD), counts
    assert counts["/scene"] == counts["/timing"] == 1 and counts["/log"] >= 2
    assert "single-slope" in meta["vtfic"]["scenario"] and len(meta["vtfic"]["scenario_sha256"]) == 64
    with open(path, "rb") as fh:
        for schema, channel, message in mcap_reader.make_reader(fh).iter_messages(topics=["/legs/RM"]):
            row = json.loads(message.data)
            assert set(row) == {"F_e", "F_d", "F_df", "F_di", "F_dis", "theta_hat", "mode", "cmd_velocity",
                                "cmd_position"}
            break
    assert not list(tmp_path.glob(".run.mcap.*.part"))


def test_foxglove_serves_the_channels_live_on_the_loopback():
    """--foxglove: a Foxglove client on ws://127.0.0.1 sees the channels advertised and one /body message per
    control period while the run runs (paced at real time)."""
    import threading
    ws_client = pytest.importorskip("websockets.sync.client", reason="websockets is not installed (test extra)")
    from vtfic.mcap_log import LiveLog
    from vtfic.sim.api import run_scenario
    from vtfic.sim.scenario import load_scenario, resolve
    sc = load_scenario("single-slope", ["run.x_end=0.2"]).with_plant("hexapod")
    live = LiveLog(resolve(sc), None, serve_port=0, pace=True)
    out = {}
    with ws_client.connect(f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        channels = {}
        while "/body" not in channels:
            msg = json.loads(ws.recv(timeout=5))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c["id"] for c in msg["channels"]})
        assert {"/body", "/tf", "/scene", "/log", "/timing"} <= set(channels)
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channels["/body"]}]}))
        runner = threading.Thread(target=lambda: out.setdefault("run", run_scenario(sc, observer=live)))
        runner.start()
        bodies = []
        try:
            while True:
                frame = ws.recv(timeout=1.0)
                if isinstance(frame, bytes) and frame[0] == 1:   # a message: op, subscription, time, payload
                    bodies.append(json.loads(frame[13:]))
        except TimeoutError:
            pass
        runner.join()
    live.finish(out["run"].result, out["run"].metrics)
    roll = out["run"].result.body["roll"]
    assert len(bodies) == len(roll)
    assert [b["roll_deg"] for b in bodies] == pytest.approx(list(np.degrees(roll)), abs=1e-12)
