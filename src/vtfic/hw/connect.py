"""``--hw URL``: the plant on the far side of a wire or a bus.

| URL | plant |
|---|---|
| ``udp://HOST:PORT`` | `HostPlant`, the wire protocol to a leg side (``vtfic fake-hw``) |
| ``canopen://CHANNEL`` | `CanopenPlant` on a real CAN interface
  (``interface`` of the config) |
| ``canopen+virtual://CHANNEL`` | the same master on python-can's virtual bus, with the simulated drives
  and the plant of `VirtualRobot` in this process |

The UDP link's address policy (`udp_link`, both sides): the loopback needs nothing; any other
address needs a key file (``--key FILE``, the same on both sides: every frame is then authenticated,
`vtfic.hw.protocol`), or ``--insecure``, which says in a warning that anyone on the network can
command the robot.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..validation import ConfigError
from . import cia402
from .can_sim import VirtualRobot
from .lockstep import HostPlant
from .protocol import Auth, ProtocolError
from .transport import Link, UdpTransport, is_loopback

MIN_KEY_BYTES = 16


def udp_address(url: str, option: str = "--hw") -> tuple[str, int]:
    """``udp://HOST:PORT`` (or ``HOST:PORT`` with ``option`` --bind) → (host, port)."""
    rest = url.removeprefix("udp://") if option == "--hw" else url
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(f"{option} = {url!r}: expected HOST:PORT with a port 0…65535")
    return host, int(port)


def read_key(path: Path):
    """The `Auth` of a key file: its bytes (trailing white space dropped), at least
    `MIN_KEY_BYTES`; e.g. ``head -c 32 /dev/urandom | base64 > robot.key``."""
    try:
        key = Path(path).read_bytes().rstrip()
    except OSError as exc:
        raise ConfigError(f"--key = {str(path)!r}: cannot read it ({exc.strerror or exc})") from None
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(
            f"--key = {str(path)!r}: {len(key)} bytes, must be at least {MIN_KEY_BYTES} "
            "(e.g. head -c 32 /dev/urandom | base64 > robot.key)"
        )
    if Path(path).stat().st_mode & 0o077:
        print(f"warning: --key {path}: others may read it (chmod 600 {path})", file=sys.stderr)
    return Auth(key)


def udp_link(
    bind: tuple[str, int] = ("127.0.0.1", 0),
    peer: tuple[str, int] | None = None,
    key: Path | None = None,
    insecure: bool = False,
    option: str = "--hw",
):
    """A `Link` on UDP under the address policy (module docstring)."""
    try:
        remote = [host for host in (bind[0], peer[0] if peer else None) if host and not is_loopback(host)]
    except ProtocolError as exc:
        raise ConfigError(f"{option}: {exc}") from None
    if peer is not None and not is_loopback(peer[0]) and bind[0] == "127.0.0.1":
        bind = ("0.0.0.0", bind[1])  # a robot elsewhere is reached from this machine's network address
    auth = None if key is None else read_key(key)
    if remote and auth is None:
        if not insecure:
            raise ConfigError(
                f"{option}: {remote[0]} is not a loopback address, so the frames must be "
                "authenticated: give --key FILE (the same file on both sides), or --insecure"
            )
        print(
            f"warning: {option} {remote[0]} with --insecure: anyone on that network can send this side "
            "well-formed frames, commands to the legs included",
            file=sys.stderr,
        )
    try:
        return Link(UdpTransport(bind, peer, allow_remote=bool(remote)), auth=auth)
    except (ProtocolError, OSError) as exc:
        raise ConfigError(f"{option}: {exc}") from None


@contextmanager
def hardware(
    url: str, realtime: bool = False, hw_config: Path | None = None, key: Path | None = None, insecure: bool = False
):
    """A factory ``resolved → plant`` for `vtfic.hw.lockstep.run_against`; what it opened is closed
    on exit.  ``key``, ``insecure``: the UDP link's (`udp_link`)."""
    if hw_config is not None and not url.startswith("canopen"):
        raise ConfigError("--hw-config is the CAN configuration: it goes with --hw canopen://…")
    if (key is not None or insecure) and not url.startswith("udp://"):
        raise ConfigError("--key and --insecure are the UDP link's: they go with --hw udp://…")
    opened = []
    if url.startswith("udp://"):
        link = udp_link(peer=udp_address(url), key=key, insecure=insecure)
        opened.append(link)

        def make(r):
            return HostPlant(link, r, realtime=realtime)
    elif url.startswith("canopen"):
        from .canopen_plant import CanopenPlant, parse_url

        scheme, channel = parse_url(url)
        cfg = cia402.load_config(hw_config)

        def make(r):
            if scheme == "canopen+virtual":
                opened.append(VirtualRobot(r.scenario, cfg, channel))
                return CanopenPlant(r, cfg, channel, "virtual", realtime)
            cia402.check_bus_load(cfg, r.params.period)
            return CanopenPlant(r, cfg, channel, cfg.interface, realtime)
    else:
        raise ConfigError(f"--hw = {url!r}: allowed udp://HOST:PORT, canopen://CHANNEL, canopen+virtual://CHANNEL")
    try:
        yield make
    finally:
        for thing in reversed(opened):
            thing.close()


def spawn_fake(sets: list[str], mode: str, tmp: Path, env: dict | None = None):
    """``vtfic fake-hw SCENARIO …`` (``sets``: the scenario and its ``--set`` pairs) in another process, in
    ``mode`` lockstep or realtime, on a free loopback port; returns (process, port) once it listens."""
    port_file = Path(tmp) / "port"
    port_file.unlink(missing_ok=True)
    fake = subprocess.Popen(
        [sys.executable, "-m", "vtfic.cli", "fake-hw", *sets, f"--{mode}", "--port-file", str(port_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=None if env is None else {**os.environ, **env},
    )
    while not port_file.exists() and fake.poll() is None:
        time.sleep(0.05)
    if not port_file.exists():
        raise ConfigError(f"vtfic fake-hw {' '.join(sets)} --{mode} ended with code {fake.returncode} before listening")
    return fake, int(port_file.read_text())
