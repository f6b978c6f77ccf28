"""The coverage-guided fuzzer (tests/fuzz/fuzz_wire.py, atheris) over the wire decoder with the link and
over the CANopen master's frame handling, for a bounded time: no input may raise (a crash is libFuzzer's
non-zero exit), and every input is accounted for by acceptance or a counted rejection."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris", reason="atheris is not installed (the test extra installs it on Linux x86-64)")

HARNESS = Path(__file__).parent / "fuzz" / "fuzz_wire.py"
SECONDS = 40


def _fuzz(target: str, tmp_path: Path) -> dict:
    stats = tmp_path / f"{target}.json"
    r = subprocess.run([sys.executable, str(HARNESS), target, str(stats), f"-max_total_time={SECONDS}", "-seed=1",
                        f"-artifact_prefix={tmp_path}/"], capture_output=True, text=True, timeout=SECONDS + 120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert not list(tmp_path.glob("crash-*"))
    return json.loads(stats.read_text())


@pytest.mark.slow
def test_the_decoder_never_raises_and_counts_every_rejection_by_reason(tmp_path):
    s = _fuzz("decoder", tmp_path)
    plain, keyed = s["rejected"]["plain"], s["rejected"]["keyed"]
    assert s["inputs"] > 10_000
    # each input is decoded once by each decoder: accepted or rejected for one counted reason
    assert sum(plain.values()) + sum(keyed.values()) + s["accepted"] == 2 * s["inputs"]
    reached = {k for k, n in plain.items() if n} | {k for k, n in keyed.items() if n}
    assert {"truncated", "bad_magic", "bad_version", "bad_type", "bad_length", "bad_crc", "bad_reserved",
            "non_finite", "bad_text", "no_tag", "bad_tag", "unexpected_tag"} <= reached
    assert s["accepted"] > 0   # the fuzzer got past every check too


@pytest.mark.slow
def test_the_canopen_master_never_raises_on_any_frame(tmp_path):
    pytest.importorskip("canopen")
    s = _fuzz("canopen", tmp_path)
    assert s["inputs"] > 1_000 and s["rejected"]["malformed_frames"] > 0
