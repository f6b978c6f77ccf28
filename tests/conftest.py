import numpy as np
import os
os.environ.setdefault("MUJOCO_GL", "egl")   # before any test imports MuJoCo (offscreen video)
import pytest

from vtfic.control import Measurement


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def measurement(force, height, velocity=0.0, speed=1.0, slope=None, t=0.0):
    force = np.atleast_1d(np.asarray(force, float))
    return Measurement(force=force, foot_height=np.broadcast_to(np.asarray(height, float), force.shape).copy(),
                       foot_velocity=np.broadcast_to(np.asarray(velocity, float), force.shape).copy(),
                       speed=speed, time=t,
                       terrain_slope=None if slope is None else np.broadcast_to(slope, force.shape).copy())


def lockstep_run(sc):
    """``sc`` run by the host over UDP in lockstep with the fake robot (`vtfic.hw.lockstep`), in process:
    the fake on a thread, the host here; returns the host's run."""
    import threading

    from vtfic.hw.lockstep import FakeHardware, run_on_host
    from vtfic.hw.transport import Link, UdpTransport

    fake_end = UdpTransport()
    host_end = UdpTransport(peer=fake_end.address)
    fake = FakeHardware(sc, Link(fake_end))
    server = threading.Thread(target=fake.serve, kwargs={"silence": 10.0})
    server.start()
    try:
        return run_on_host(sc, Link(host_end))
    finally:
        server.join(20)
        fake_end.close()
        host_end.close()
