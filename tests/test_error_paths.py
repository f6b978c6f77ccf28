"""Every foreseen error of the hardware commands gives one line on stderr, its documented exit code, and no
traceback (the slower paths, which need a peer or a signal, are in test_hw_lockstep.py and test_hw_wire.py:
no fake, another configuration, Ctrl-C once and twice)."""

import pytest
from click.testing import CliRunner

from vtfic.cli import EXIT_BAD_INPUT, main

RUN = ["run", "single-slope", "--out", "OUT", "--quiet"]


@pytest.mark.parametrize("args, needle", [
    (RUN + ["--plant", "hw"], "--plant hw and --hw URL go together"),
    (RUN + ["--hw", "udp://127.0.0.1:9"], "--plant hw and --hw URL go together"),
    (RUN + ["--stop-linger", "1"], "--stop-linger holds a hardware run's stop"),
    (RUN + ["--key", "KEY"], "--key and --insecure are the hardware link's"),
    (RUN + ["--insecure"], "--key and --insecure are the hardware link's"),
    (RUN + ["--plant", "hw", "--hw", "udp://10.0.0.2:9"], "10.0.0.2 is not a loopback address"),
    (RUN + ["--plant", "hw", "--hw", "udp://239.1.1.1:9"], "multicast is never used"),
    (RUN + ["--plant", "hw", "--hw", "udp://localhost"], "expected HOST:PORT"),
    (RUN + ["--plant", "hw", "--hw", "udp://::1:9"], "IPv4 only"),
    (RUN + ["--plant", "hw", "--hw", "udp://robot.local:9"], "give an IP address"),
    (RUN + ["--plant", "hw", "--hw", "tcp://127.0.0.1:9"], "allowed udp://HOST:PORT"),
    (RUN + ["--plant", "hw", "--hw", "udp://127.0.0.1:9", "--key", "MISSING"], "cannot read it"),
    (RUN + ["--plant", "hw", "--hw", "udp://127.0.0.1:9", "--key", "SHORT"], "must be at least 16"),
    (RUN + ["--plant", "hw", "--hw", "canopen+virtual://x", "--key", "KEY"], "they go with --hw udp://"),
    (RUN + ["--plant", "hw", "--hw", "udp://127.0.0.1:9", "--hw-config", "KEY"], "--hw-config is the CAN"),
    (["fake-hw", "single-slope"], "give --lockstep or --realtime"),
    (["fake-hw", "single-slope", "--lockstep", "--bind", "10.1.2.3:0"], "10.1.2.3 is not a loopback address"),
    (["fake-hw", "single-slope", "--lockstep", "--bind", "127.0.0.1"], "expected HOST:PORT"),
    (["fake-hw", "single-slope", "--lockstep", "--key", "SHORT"], "must be at least 16"),
])
def test_each_foreseen_hardware_error_is_one_line_with_its_exit_code(args, needle, tmp_path):
    key, short = tmp_path / "robot.key", tmp_path / "short.key"
    key.write_bytes(b"k" * 32)
    key.chmod(0o600)
    short.write_bytes(b"short")
    short.chmod(0o600)
    where = {"OUT": tmp_path / "out", "KEY": key, "SHORT": short, "MISSING": tmp_path / "missing.key"}
    r = CliRunner().invoke(main, [str(where.get(a, a)) for a in args])
    assert r.exit_code == EXIT_BAD_INPUT, (r.output, r.exception)
    assert isinstance(r.exception, SystemExit)            # never an exception that escaped
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
