"""``--hw URL``: the plant on the far side of a wire or a bus.

| URL | plant |
|---|---|
| ``udp://HOST:PORT`` | :class:`~vtfic.hw.lockstep.HostPlant`, the wire protocol to a leg side (``vtfic fake-hw``) |
| ``canopen://CHANNEL`` | :class:`~vtfic.hw.canopen_plant.CanopenPlant` on a real CAN interface (``interface`` of the config) |
| ``canopen+virtual://CHANNEL`` | the same master on python-can's virtual bus, with the simulated drives and the plant of :class:`~vtfic.hw.can_sim.VirtualRobot` in this process |
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Optional

from ..validation import ConfigError


def udp_address(url: str, option: str = "--hw") -> tuple[str, int]:
    """``udp://HOST:PORT`` (or ``HOST:PORT`` with ``option`` --bind) → (host, port)."""
    rest = url.removeprefix("udp://") if option == "--hw" else url
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(f"{option} = {url!r}: expected HOST:PORT with a port 0…65535")
    return host, int(port)


@contextmanager
def hardware(url: str, realtime: bool = False, hw_config: Optional[Path] = None):
    """A factory ``resolved → plant`` for :func:`vtfic.hw.lockstep.run_against`; what it opened is closed
    on exit."""
    opened = []
    if url.startswith("udp://"):
        from .lockstep import HostPlant
        from .protocol import ProtocolError
        from .transport import Link, UdpTransport
        try:
            link = Link(UdpTransport(peer=udp_address(url)))
        except ProtocolError as exc:
            raise ConfigError(f"--hw = {url!r}: {exc}") from None
        opened.append(link)

        def make(r):
            return HostPlant(link, r, realtime=realtime)
    elif url.startswith("canopen"):
        from . import cia402
        from .canopen_plant import CanopenPlant, parse_url
        scheme, channel = parse_url(url)
        cfg = cia402.load_config(hw_config)

        def make(r):
            if scheme == "canopen+virtual":
                from .can_sim import VirtualRobot
                opened.append(VirtualRobot(r.scenario, cfg, channel))
                return CanopenPlant(r, cfg, channel, "virtual", realtime)
            cia402.check_bus_load(cfg, r.params.period)
            return CanopenPlant(r, cfg, channel, cfg.interface, realtime)
    else:
        raise ConfigError(f"--hw = {url!r}: allowed udp://HOST:PORT, canopen://CHANNEL, canopen+virtual://CHANNEL")
    if hw_config is not None and not url.startswith("canopen"):
        raise ConfigError("--hw-config is the CAN configuration: it goes with --hw canopen://…")
    try:
        yield make
    finally:
        for thing in reversed(opened):
            thing.close()
