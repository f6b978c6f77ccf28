"""Command-line interface: a thin layer over the library.  Exit codes: 0 ok, 2 bad input, 1 failure."""

from __future__ import annotations

import difflib
import importlib.util
import json
import math
import os
import sys
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, cast

import click
from click.shell_completion import CompletionItem

from .io import write_atomic, write_json
from .validation import ConfigError

if TYPE_CHECKING:
    from tqdm import tqdm

    from .analysis.metrics import RunMetrics


def _progress(msg: str) -> None:
    click.echo(f"  … {msg}", err=True)


class _Steps:
    """Progress of an experiment or the reproduction: a bar over its steps (each "… done" message), with
    the latest message and tqdm's remaining time beside it, on a terminal; elsewhere the messages as lines,
    each finished step with the count and an ETA; nothing when quiet.

    The ETA is the time so far scaled by the steps' expected sizes, ``weights`` (one per step, in order; the
    reproduction's: `vtfic.experiments.registry.step_weights`): the time left is elapsed × (the weights
    still to come) / (the weights done), so a machine twice as slow gets an ETA twice as long.  Without
    weights every step counts the same."""

    def __init__(self, total: int, quiet: bool, weights: list[float] | None = None):
        self.bar = _Bar("step", quiet)
        self.total, self.done, self.quiet = total, 0, quiet
        self.weights = weights if weights is not None and len(weights) == total else [1.0] * total
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        finished = " done in " in msg
        if finished:
            self.done += 1
        if self.bar.quiet:
            if self.quiet:
                return
            if finished:
                elapsed = time.perf_counter() - self.t0
                done = sum(self.weights[: self.done])
                left = elapsed * sum(self.weights[self.done :]) / done if done > 0 else 0.0
                msg += f" [step {self.done}/{self.total}, {elapsed:.0f} s so far, about {left:.0f} s left]"
            _progress(msg)
            return
        self.bar.show(self.done, self.total)
        cast("tqdm", self.bar.bar).set_description_str(msg[:60], refresh=True)  # not quiet: show() made it

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.bar.__exit__(*exc)


#: exit codes: 1 a run with non-finite commands or failed runs in a sweep, 2 bad input (one line naming the
#: field), 3 a controller of the API that failed (it raised, or returned the wrong shape; the run directory
#: records the stop), 4 a hardware run ended early by a lost link or an operator's Ctrl-C (status stopped), 5 the
#: wire protocol refused the peer or got no answer (hw.protocol.ProtocolError: no fake or robot listening,
#: another configuration, another key), 130 a second Ctrl-C (quit at once; the robot was sent its stop)
EXIT_BAD_INPUT, EXIT_CONTROLLER_FAILED, EXIT_STOPPED, EXIT_PROTOCOL, EXIT_INTERRUPTED = 2, 3, 4, 5, 130


class _Group(click.Group):
    """The commands, with every foreseen error as one line on stderr and its exit code, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ConfigError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            click.echo(
                "interrupted: quit at once (a robot on --plant hw was sent its stop and the link closed)", err=True
            )
            sys.exit(EXIT_INTERRUPTED)
        except Exception as exc:
            # imported only now: importing them first would load numba before --backend numpy chose to
            # disable it (_use_backend)
            from .control.api import ControllerFailure
            from .hw.protocol import ProtocolError

            if isinstance(exc, ControllerFailure):
                click.echo(f"error: {exc}", err=True)
                sys.exit(EXIT_CONTROLLER_FAILED)
            if isinstance(exc, ProtocolError):
                click.echo(f"error: {exc}", err=True)
                sys.exit(EXIT_PROTOCOL)
            raise


def _print_versions(ctx, _param, value) -> None:
    """``--version``: vtfic and the dependencies that change results (numpy, numba, MuJoCo)."""
    if not value or ctx.resilient_parsing:
        return
    parts = []
    for name in ("vtfic", "numpy", "numba", "mujoco"):
        try:
            parts.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            parts.append(f"{name} (not installed)")
    click.echo(", ".join(parts))
    ctx.exit()


def _complete_scenario(ctx, param, incomplete: str):
    """Shell completion of a scenario argument: the built-in names, then YAML files."""
    from .sim.scenario import builtin_names

    names = [CompletionItem(n) for n in builtin_names() if n.startswith(incomplete)]
    return names + [CompletionItem(incomplete, type="file")]


def _complete_experiment(ctx, param, incomplete: str):
    from .experiments.registry import EXPERIMENTS

    return [n for n in EXPERIMENTS if n.startswith(incomplete)]


@click.group(cls=_Group)
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_versions,
    help="vtfic's version and those of numpy, numba and MuJoCo",
)
def main() -> None:
    """vtfic — variable target force impedance control: run, analyse, reproduce.

    Shell completion (commands, options, scenario and experiment names): add
    eval "$(_VTFIC_COMPLETE=bash_source vtfic)" to ~/.bashrc (zsh_source, fish_source for those shells).
    """


@main.command("list")
def list_cmd() -> None:
    """List built-in scenarios, controller presets and experiments."""
    from .control import PRESET_SUMMARY
    from .experiments.registry import EXPERIMENTS
    from .sim.scenario import _read_yaml, builtin_names

    click.echo("scenarios:")
    for name in builtin_names():
        click.echo(f"  {name:16s} {_read_yaml(name).get('description', '').strip()[:90]}")
    click.echo("presets:")
    for name, text in PRESET_SUMMARY.items():
        click.echo(f"  {name:16s} {text}")
    _list_installed_controllers()
    click.echo("experiments:")
    for name, (_, text, _) in EXPERIMENTS.items():
        click.echo(f"  {name:16s} {text}")


def _list_installed_controllers() -> None:
    """The controllers installed packages declare (entry point group vtfic.controllers), each loaded and
    checked; one that does not load is listed with why."""
    from .control import api

    eps = api.entry_points()
    if not eps:
        return
    click.echo(f"installed controllers ({api.ENTRY_POINT_GROUP}):")
    for name in sorted(eps):
        try:
            text = api.describe(api.find(name))
        except ConfigError as exc:
            text = f"does not load: {exc}"
        click.echo(f"  {name:16s} {text}")


class _Bar:
    """A progress bar on stderr (tqdm: done, rate, ETA, and any counts given), or nothing when quiet."""

    def __init__(self, unit: str, quiet: bool):
        self.bar: tqdm | None
        self.unit, self.bar = unit, None
        self.quiet = quiet or not sys.stderr.isatty()  # no bar in logs and pipes

    def show(self, done: int, total: int, **counts) -> None:
        if self.quiet:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit=self.unit, file=sys.stderr, dynamic_ncols=True)
        self.bar.update(done - self.bar.n)
        if counts:
            self.bar.set_postfix(**counts, refresh=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()


_BACKEND = click.option(
    "--backend",
    type=click.Choice(["numpy", "numba"]),
    default=None,
    help="numba (compiled, the default) or numpy (the same kernels uncompiled, for debugging)",
)


def _use_backend(backend: str | None) -> None:
    """Every run of this command takes this backend (``VTFIC_BACKEND``, inherited by worker processes).

    numpy is the kernels run uncompiled: before numba is first imported, ``NUMBA_DISABLE_JIT=1`` makes this
    whole process tree uncompiled; after it (the CLI called in-process), each run goes to an uncompiled
    child (`vtfic.sim.api.run_scenario`)."""
    if backend:
        os.environ["VTFIC_BACKEND"] = backend
    if backend == "numpy" and "numba" not in sys.modules:  # numba reads it when first imported
        os.environ["NUMBA_DISABLE_JIT"] = "1"


_KEY = click.option(
    "--key",
    "key",
    type=click.Path(path_type=Path),
    default=None,
    metavar="FILE",
    help="authenticate every frame with this key file (the same on both sides; needed for any "
    "address but the loopback; docs/hardware.md)",
)
_INSECURE = click.option(
    "--insecure", is_flag=True, help="allow a non-loopback address without --key (a warning says what that risks)"
)


@main.command()
@click.argument("scenario", shell_complete=_complete_scenario)
@click.option(
    "--plant",
    default=None,
    type=click.Choice(["leg", "hexapod", "mujoco", "hw"]),
    help="plant (default: the scenario's; mujoco needs the vtfic[mujoco] extra; hw: the robot or "
    "the fake hardware at --hw)",
)
@click.option(
    "--hw",
    "hw_url",
    default=None,
    metavar="URL",
    help="with --plant hw: udp://HOST:PORT (the leg side; vtfic fake-hw prints it), canopen://CHANNEL "
    "(a CAN interface) or canopen+virtual://CHANNEL (simulated CiA 402 drives)",
)
@click.option(
    "--hw-config",
    type=click.Path(path_type=Path),
    default=None,
    help="with --hw canopen…: the CAN configuration (default: vtfic/hw/canopen.yaml)",
)
@click.option(
    "--controller",
    "preset",
    default=None,
    metavar="NAME",
    help="a preset, an installed controller, module:Class or file.py:Class (docs/controllers.md; "
    "default: the scenario's)",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="result directory (default: runs/<scenario>-<preset>-<UTC time>/)",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a scenario key (dotted keys reach nested fields), e.g. speed=1.5",
)
@click.option(
    "--video",
    type=click.Path(path_type=Path),
    default=None,
    help="MuJoCo plant: render an MP4 (or .gif) offscreen (MUJOCO_GL=egl or osmesa)",
)
@click.option("--quiet", is_flag=True, help="no progress bar")
@click.option(
    "--plots",
    is_flag=True,
    help="also draw overview.png: every leg's force and foot path, and the "
    "attitude (about 1 s more; compare and report draw from the time series without it)",
)
@click.option(
    "--csv",
    "as_csv",
    is_flag=True,
    help="write the time series as timeseries.csv instead of "
    "timeseries.parquet (about 4× the size and 10× the writing time)",
)
@click.option(
    "--realtime",
    is_flag=True,
    help="with --plant hw: pace the loop on the clock (SCHED_FIFO where permitted); metrics.json gets the timing",
)
@click.option(
    "--stop-linger",
    "linger",
    type=click.FloatRange(0, 60),
    default=None,
    metavar="SECONDS",
    help="with --plant hw: after the supervisor stops the robot for a lost link, hold the stop this long, "
    "then end the run (status stopped, exit code 4; default 0.5 s)",
)
@click.option(
    "--mcap",
    "mcap_path",
    type=click.Path(path_type=Path),
    default=None,
    help="also write the run as an MCAP file for Foxglove/Lichtblick (extra vtfic[hw]; docs/hardware.md)",
)
@click.option(
    "--foxglove",
    "foxglove_port",
    type=click.IntRange(0, 65535),
    default=None,
    metavar="PORT",
    help="serve the run live to Foxglove/Lichtblick on ws://127.0.0.1:PORT (0: any free port); a "
    "simulation is then paced at real time so it can be watched",
)
@_KEY
@_INSECURE
@_BACKEND
def run(
    scenario: str,
    plant: str | None,
    hw_url: str | None,
    hw_config: Path | None,
    preset: str | None,
    out: Path | None,
    sets: tuple[str, ...],
    video: Path | None,
    quiet: bool,
    plots: bool,
    as_csv: bool,
    realtime: bool,
    linger: float | None,
    mcap_path: Path | None,
    foxglove_port: int | None,
    key: Path | None,
    insecure: bool,
    backend: str | None,
) -> None:
    """Run SCENARIO (a built-in name or a YAML path) and write a result directory."""
    _use_backend(backend)  # before any import that loads numba
    from .runs import run_to_dir
    from .sim.scenario import load_scenario

    overrides = {"control": {"preset": preset}} if preset else {}
    if backend:
        overrides["run"] = {"backend": backend}
    sc = load_scenario(scenario, sets, **overrides)  # first: a misspelt scenario is the first error
    if out is None:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        out = Path("runs") / f"{sc.name}-{sc.control.controller.label}-{stamp}"
    t0 = time.perf_counter()
    if (plant == "hw") != (hw_url is not None):
        raise ConfigError("--plant hw and --hw URL go together")
    if linger is not None and plant != "hw":
        raise ConfigError("--stop-linger holds a hardware run's stop: it needs --plant hw")
    if realtime and plant != "hw":
        raise ConfigError("--realtime paces a hardware run: it needs --plant hw (a simulation runs as fast as it can)")
    if (key is not None or insecure) and plant != "hw":
        raise ConfigError("--key and --insecure are the hardware link's: they need --plant hw")
    # live: a hardware run logs as it runs, and --foxglove serves any run as it runs; a simulation's MCAP
    # alone is written from the finished run (the compiled loops have no observer)
    live = None
    if foxglove_port is not None or (mcap_path is not None and plant == "hw"):
        from .mcap_log import LiveLog
        from .sim.scenario import resolve

        live = LiveLog(
            resolve(sc.with_plant("hexapod") if plant == "hw" else sc.with_plant(plant or sc.plant.kind)),
            mcap_path,
            foxglove_port,
            pace=plant != "hw",
        )
        if live.port is not None:
            click.echo(f"serving the run live on ws://127.0.0.1:{live.port} (Foxglove: open connection)", err=True)
    if plant == "hw":
        from .runs import run_hw_to_dir

        assert hw_url is not None  # checked above: --plant hw and --hw URL go together
        r = run_hw_to_dir(sc, hw_url, out, realtime, hw_config, live, linger, key, insecure, plots, as_csv)
        click.echo(_timing_line(r.metrics), err=True)
    else:
        with _Bar("%", quiet) as bar:
            r = run_to_dir(
                sc,
                out,
                plant,
                progress=lambda f: bar.show(round(100 * f), 100),
                video=video,
                observer=live,
                plots=plots,
                csv=as_csv,
            )
    label = sc.control.controller.label
    failure = r.result.failure
    if failure is not None:  # the run directory holds what ran, its manifest the stop (status failed)
        click.echo(f"error: {failure['message']}; the periods before it are in {out}", err=True)
        sys.exit(EXIT_CONTROLLER_FAILED)
    stop = r.result.stopped
    if stop is not None:  # one line: what happened; the metrics below cover the periods before it
        click.echo(
            f"stopped: {stop['reason']}; the robot stopped at t = {stop['time_s']:.3f} s; the metrics "
            f"cover the {len(r.result.time)} periods before the end; written to {out}",
            err=True,
        )
    click.echo(f"{sc.name} / {label} at {sc.speed:g} m/s: {time.perf_counter() - t0:.2f} s wall, written to {out}")
    if live is not None:
        path = live.finish(r.result, r.metrics)
        if path is not None:
            click.echo(f"  MCAP: {path} (written as the run ran)")
    elif mcap_path is not None:
        from .mcap_log import write_run

        click.echo(f"  MCAP: {write_run(mcap_path, r)}")
    for leg, phases in r.metrics.dev_f.items():
        click.echo(f"  dev_f {leg}: " + ", ".join(f"{k} {v:.1f} N" for k, v in phases.items() if v is not None))
    if r.metrics.settling_s is not None or r.metrics.overshoot_pct is not None:
        ts, ov = r.metrics.settling_s, r.metrics.overshoot_pct
        settling = "none (never within 10 % of the step)" if ts is None else f"{ts:.3f} s"
        overshoot = "—" if ov is None else f"{ov:.2f} %"
        click.echo(f"  settling {settling}, overshoot {overshoot}")
    if r.metrics.non_finite_commands:
        click.echo(f"  non-finite commands: {r.metrics.non_finite_commands}", err=True)
        sys.exit(1)
    if r.result.stopped is not None:
        sys.exit(EXIT_STOPPED)


@main.command("resolve")
@click.argument("scenario", shell_complete=_complete_scenario)
@click.option(
    "--plant",
    default=None,
    type=click.Choice(["leg", "hexapod", "mujoco"]),
    help="resolve on this plant (default: the scenario's)",
)
@click.option("--controller", default=None, metavar="NAME", help="as vtfic run's --controller")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="override a scenario key, as vtfic run's")
def resolve_cmd(scenario: str, plant: str | None, controller: str | None, sets: tuple[str, ...]) -> None:
    """Print every value a run of SCENARIO uses, as YAML, each with where it comes from (user, scenario,
    preset, plant, plant facts, default)."""
    from .sim.provenance import explain, to_yaml

    click.echo(to_yaml(explain(scenario, sets, controller, plant)), nl=False)


def _timing_line(metrics: RunMetrics) -> str:
    t = metrics.timing or {}
    if metrics.link is not None:
        link = metrics.link
        line = f"  link: {link['received']} frames in, {link['lost']} lost, {link['missed_measurements']} missed"
    else:
        can = metrics.can or {}
        line = (
            f"  CAN: {can['sync']} SYNC, {can['missed_cycles']} missed cycles, {can['emcy']} EMCY, "
            f"{can['heartbeat_losses']} heartbeat losses"
        )
    if t.get("realtime"):
        lat = t["lateness_us"]
        line += (
            f"; lateness p50 {lat['p50']:.0f} µs, p99 {lat['p99']:.0f} µs, p99.9 {lat['p99.9']:.0f} µs, "
            f"max {lat['max']:.0f} µs; {t['missed_deadlines']} missed deadlines ({t['scheduler']})"
        )
    if metrics.stopped_at_s is not None:
        line += f"; the robot stopped at {metrics.stopped_at_s:.3f} s"
    return line


@main.command("fake-hw")
@click.argument("scenario", shell_complete=_complete_scenario)
@click.option("--plant", type=click.Choice(["hexapod", "mujoco"]), default="hexapod", show_default=True)
@click.option(
    "--bind",
    "bind",
    default="127.0.0.1:0",
    show_default=True,
    metavar="HOST:PORT",
    help="where to listen (port 0: any free port; another address than the loopback needs --key or --insecure)",
)
@click.option(
    "--lockstep",
    "mode",
    flag_value="lockstep",
    help="one control period per round of commands (deterministic, faster than real time, for CI)",
)
@click.option("--realtime", "mode", flag_value="realtime", help="on its own 1/T clock, with the leg-side watchdog")
@click.option("--port-file", type=click.Path(path_type=Path), default=None, help="write the port here (atomically)")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="override a scenario key")
@click.option(
    "--mcap",
    "mcap_path",
    type=click.Path(path_type=Path),
    default=None,
    help="log the fake's side (its plant, the commands it applied) as MCAP while it serves",
)
@_KEY
@_INSECURE
def fake_hw(
    scenario: str,
    plant: str,
    bind: str,
    mode: str | None,
    port_file: Path | None,
    sets: tuple[str, ...],
    mcap_path: Path | None,
    key: Path | None,
    insecure: bool,
) -> None:
    """Serve SCENARIO's robot over the wire protocol (docs/hardware.md) until the host says goodbye."""
    from .hw.connect import udp_address, udp_link
    from .hw.lockstep import FakeHardware
    from .sim.scenario import load_scenario

    if mode is None:
        raise ConfigError("fake-hw: give --lockstep or --realtime")
    sc = load_scenario(scenario, sets).with_plant("hexapod")
    link = udp_link(udp_address(bind, "--bind"), key=key, insecure=insecure, option="--bind")
    transport = link.transport
    host, port = transport.address
    live = None
    if mcap_path is not None:
        from .mcap_log import LiveLog
        from .sim.scenario import resolve

        live = LiveLog(resolve(sc), mcap_path)
    fake = FakeHardware(sc, link, plant, log=live)
    click.echo(f"fake hardware ({plant}, {mode}) listening on {host}:{port}", nl=True)
    sys.stdout.flush()
    if port_file is not None:
        write_atomic(port_file, str(port))
    try:
        why = fake.serve() if mode == "lockstep" else fake.serve_realtime()
    finally:
        transport.close()
        if fake.log is not None:
            click.echo(f"MCAP: {fake.log.finish()}")
    click.echo(
        f"stopped: {why} after {fake.steps} periods; link {fake.link.counters}"
        + (f"; {fake.answered} command rounds answered" if mode == "realtime" else "")
    )


_WORKERS = click.option(
    "--workers",
    type=click.IntRange(1, 64),
    default=None,
    help="parallel simulation processes (default: CPU count, at most 4)",
)


@main.command()
@click.argument("name", shell_complete=_complete_experiment)
@click.option("--out", type=click.Path(path_type=Path), required=True)
@click.option("--fast", is_flag=True, help="smaller sweep (CI)")
@click.option(
    "--plant",
    type=click.Choice(["hexapod", "mujoco", "both"]),
    default="hexapod",
    show_default=True,
    help="six-leg experiments: on the reduced hexapod, on MuJoCo, or both",
)
@_WORKERS
@_BACKEND
@click.option("--quiet", is_flag=True, help="no progress")
def experiment(
    name: str, out: Path, fast: bool, plant: str, workers: int | None, backend: str | None, quiet: bool
) -> None:
    """Run one experiment (see `vtfic list`) and write its report."""
    _use_backend(backend)  # before any import that loads numba
    from .experiments import registry

    if name not in registry.EXPERIMENTS:
        near = difflib.get_close_matches(name, list(registry.EXPERIMENTS), n=1)
        raise ConfigError(
            f"experiment = {name!r}: must be one of {', '.join(registry.EXPERIMENTS)}"
            + (f"; did you mean {near[0]!r}?" if near else "")
        )
    with _Steps(registry.step_count([name], plant), quiet, registry.step_weights([name], plant, fast)) as steps:
        path = registry.run(
            [name],
            out,
            fast,
            steps,
            command=f"experiment {name}",
            workers=workers,
            fault_matrix=(name == "faults"),
            plant=plant,
        )
    click.echo(f"report: {path}")


def _default_plant() -> str:
    """'both' when the MuJoCo extra is installed, else 'hexapod'."""
    return "both" if importlib.util.find_spec("mujoco") is not None else "hexapod"


_SIX_LEG_PLANT = click.option(
    "--plant",
    type=click.Choice(["hexapod", "mujoco", "both"]),
    default=None,
    help="six-leg experiments on the reduced hexapod, on MuJoCo, or both "
    "(default: both when vtfic[mujoco] is installed)",
)


@main.command()
@click.option("--out", type=click.Path(path_type=Path), default=Path("results/reproduction"), show_default=True)
@click.option("--fast", is_flag=True, help="smaller sweep (CI)")
@_SIX_LEG_PLANT
@_WORKERS
@_BACKEND
@click.option("--quiet", is_flag=True, help="no progress")
def reproduce(out: Path, fast: bool, plant: str | None, workers: int | None, backend: str | None, quiet: bool) -> None:
    """Run every experiment of the paper; write report.md, report.html, results.json and figures/."""
    _use_backend(backend)  # before any import that loads numba
    from .experiments import registry

    t0 = time.perf_counter()
    names = [n for n in registry.EXPERIMENTS if n not in registry.BEYOND_REPRODUCTION]
    plant = plant or _default_plant()
    with _Steps(registry.step_count(names, plant), quiet, registry.step_weights(names, plant, fast)) as steps:
        path = registry.run(names, out, fast, steps, command="reproduce", workers=workers, plant=plant)
    click.echo(
        f"reproduction finished in {time.perf_counter() - t0:.1f} s; report: {path} (and {path.with_suffix('.html')})"
    )


@main.command("report")
@click.argument("runs", nargs=-1, type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="summary Markdown file (RUNS); the folder for report.md and report.html (--from)",
)
@click.option(
    "--from",
    "from_results",
    type=click.Path(path_type=Path),
    default=None,
    metavar="RESULTS_JSON",
    help="re-render a reproduction's report.md and report.html from its results.json and figures/",
)
@click.option(
    "--readme",
    type=click.Path(path_type=Path),
    default=None,
    metavar="README_MD",
    help="with --from: write the README's generated figures from the results instead (between its markers)",
)
@click.option("--allow-incomplete", is_flag=True, help="list incomplete or corrupt runs instead of refusing")
def report_cmd(
    runs: tuple[Path, ...], out: Path | None, from_results: Path | None, readme: Path | None, allow_incomplete: bool
) -> None:
    """Verify run directories (manifest, checksums) and summarise their metrics in one table; or, with
    --from, re-render a reproduction's report without simulating (with --readme: the README's figures)."""
    from .sim.results import load_run

    if readme is not None and from_results is None:
        raise ConfigError("report: --readme needs --from RESULTS_JSON (the reproduction it shows)")
    if from_results is not None:
        if runs:
            raise ConfigError("report: give either RUNS or --from RESULTS_JSON, not both")
        from .analysis.tables.reproduction import load
        from .report import front, reproduction

        if readme is not None:
            click.echo(f"report: the figures of {front.write_readme(load(from_results), readme)} written")
            return
        path = reproduction.render_from(from_results, out)
        click.echo(
            f"report: {path} (and {path.with_suffix('.html')}, {path.with_suffix('.html').stat().st_size / 1e6:.1f} MB)"
        )
        return
    if not runs or out is None:
        raise ConfigError("report: give run directories and --out FILE, or --from RESULTS_JSON")
    records = [load_run(p) for p in runs]
    bad = [r for r in records if not r.ok]
    for r in bad:
        click.echo(f"{r.path}: {r.status}: {r.reason}", err=True)
    if bad and not allow_incomplete:
        click.echo(f"refusing to report {len(bad)} incomplete or corrupt run(s); use --allow-incomplete", err=True)
        sys.exit(1)
    lines = [
        "| run | status | scenario | preset | speed [m/s] | dev_f RM all [N] | max roll [deg] | mode changes "
        "| guard trips | faults injected |",
        "|" + "---|" * 10,
    ]
    for r in records:
        if not r.ok:
            lines.append(f"| {r.path} | {r.status}: {r.reason} |" + " |" * 8)
            continue
        m, sc = r.metrics, r.scenario
        dev = m.dev_f.get("RM", next(iter(m.dev_f.values())))["all"]
        roll = m.max_abs_roll_deg
        lines.append(
            f"| {r.path} | complete | {sc['name']} | {sc['control']['preset']} | {sc['speed']:g} | "
            f"{dev:.1f} | {'—' if roll is None else f'{roll:.2f}'} | {len(m.mode_changes)} | "
            f"{m.guard_trips} | {m.faults_injected} |"
        )
    write_atomic(out, "\n".join(lines) + "\n")
    click.echo(f"{len(records) - len(bad)} complete run(s) summarised in {out}")


@main.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="the page (self-contained HTML)")
def compare(runs: tuple[Path, ...], out: Path) -> None:
    """Put run directories side by side: metrics with ratios, forces per leg, scenario differences."""
    from .report import compare as cmp
    from .sim.results import load_run

    records = [load_run(p) for p in runs]
    bad = [r for r in records if not r.ok]
    for r in bad:
        click.echo(f"{r.path}: {r.status}: {r.reason}", err=True)
    if bad:
        click.echo(f"refusing to compare {len(bad)} incomplete or corrupt run(s)", err=True)
        sys.exit(1)
    path = cmp.write(records, out)
    click.echo(f"{len(records)} runs compared in {path} ({path.stat().st_size / 1e6:.1f} MB)")


@main.command()
@click.option(
    "--period-ms",
    "periods",
    multiple=True,
    type=float,
    default=(1.0, 2.0, 5.0, 7.0, 10.0),
    show_default=True,
    help="control periods T [ms]",
)
@click.option("--error", type=float, default=600.0, show_default=True, help="force error |e| for K_max [N]")
@click.option("--power", type=float, default=3.0, show_default=True, help="FCAC power m")
@click.option(
    "--gain",
    "gains",
    multiple=True,
    type=float,
    default=(1.0,),
    show_default=True,
    help="frozen loop gains g for the spectral radius",
)
@click.option(
    "--preset",
    "preset_name",
    default=None,
    help="take the impedance (M^d, B^d, K^d) of this preset, and check its whole loop",
)
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def stability(periods, error, power, gains, preset_name, as_json) -> None:
    """Poles, Popov/circle check and sampled-loop stability (K_max) of the in-contact loop (the IC loop
    with FCAC's power feed-forward); with --preset also the spectral radius of that preset's whole loop
    (the 'dob' observer and Q filter, FCAC, the adaptive tracking) on both actuators and three grounds."""
    from .analysis import stability as st
    from .control import ContactModelParams, ImpedanceParams, preset

    for name, value, lo in (("--period-ms", min(periods), 0.0), ("--error", error, 0.0)):
        if not value > lo:
            raise ConfigError(f"{name} = {value}: must be > {lo}")
    if power < 0:
        raise ConfigError(f"--power = {power}: must be ≥ 0")
    cp = preset(preset_name) if preset_name else None
    imp = cp.impedance if cp else ImpedanceParams()
    table = st.analysis_table(imp, ContactModelParams(), [p * 1e-3 for p in periods], gains, error, power)
    linear = cp is not None and st.is_linear(cp)
    preset_loop = st.preset_loops(cp) if linear and cp is not None else None
    body_lqr = None
    if cp is not None and cp.attitude.lqr.enabled:
        from .control.lqr import closed_loop_radius, loop_bandwidth, lqr_gains

        w = loop_bandwidth(cp)
        body_lqr = {
            "gains": lqr_gains(cp.attitude.lqr, cp.period, w).tolist(),
            "rho": closed_loop_radius(cp.attitude.lqr, cp.period, w),
            "force_loop_bandwidth_hz": None if w is None else w / (2 * math.pi),
        }
    if as_json:
        extra = {"preset_loop": preset_loop, "body_lqr": body_lqr}
        click.echo(json.dumps({**table.to_json(), **{k: v for k, v in extra.items() if v is not None}}, indent=2))
        return
    for model in ("P1", "P2"):
        pop = table.popov[model]
        click.echo(
            f"{model}: continuous poles {table.continuous[model]} 1/s; Popov holds: {pop.holds} "
            f"(q = {pop.q:.3g}); circle: {pop.circle_holds}"
        )
    click.echo(
        f"{'contact':8s}{'disc.':7s}{'T [ms]':>8s}"
        + "".join(f"{'rho(g=' + format(g, 'g') + ')':>14s}" for g in gains)
        + f"{'g_max':>12s}{'K_max':>12s}"
    )
    for row in table.sampled:
        click.echo(
            f"{row.model:8s}{row.discretisation:7s}{row.period_s * 1e3:8g}"
            + "".join(f"{row.rho[g]:14.4f}" for g in gains)
            + f"{row.g_max:12.4g}{row.K_max:12.3g}"
        )
    click.echo(f"(K_max at |e| = {error:g} N, m = {power:g})")
    if cp is not None and not linear:
        click.echo(
            f"{preset_name}: its FDFE ({cp.fdfe.force_form} form, trigger "
            f"{'on' if cp.fdfe.trigger.enabled else 'off'}) switches on the slope estimate or the event "
            "trigger; its whole loop is not linear and is not analysed"
        )
    if preset_loop is not None and cp is not None:
        click.echo(
            f"{preset_name}: the whole loop at T = {cp.period * 1e3:g} ms on P2 ground (single leg, "
            "hip fixed); spectral radius < 1 is stable"
        )
        for loop in preset_loop:
            click.echo(
                f"  {loop['legs']:21s} {loop['actuator']:27s} k^e {loop['k_e']:7g} N/m, b^e {loop['b_e']:7g} N·s/m, "
                f"FCAC error {loop['fcac_error']:5g} N: rho = {loop['rho']:.5f}"
                + ("" if loop["rho"] < 1 else "  UNSTABLE")
            )
    if body_lqr is not None:
        body = body_lqr
        bw = body["force_loop_bandwidth_hz"]
        loops, cols = (
            ("ideal force loops", "[q, q̇, ∫q]") if bw is None else (f"force loops a {bw:.3g} Hz lag", "[q, q̇, ∫q, u_a]")
        )
        click.echo(
            f"{preset_name}: body LQR (rigid body, {loops}), gains {cols} heave "
            + ", pitch ".join(" ".join(f"{g:.4g}" for g in row) for row in body["gains"][:2])
            + ", roll "
            + " ".join(f"{g:.4g}" for g in body["gains"][2])
            + f"; closed-loop rho = {body['rho']:.5f}"
            + ("" if body["rho"] < 1 else "  UNSTABLE")
        )


@main.command()
@click.option("--out", type=click.Path(path_type=Path), default=None, help="write the figures as JSON")
@click.option(
    "--docs",
    type=click.Path(path_type=Path),
    default=None,
    metavar="PAGE_MD",
    help="also write the figures as the benchmarks page (docs/benchmarks.md)",
)
@click.option(
    "--from",
    "from_json",
    type=click.Path(path_type=Path, exists=True, dir_okay=False),
    default=None,
    metavar="BENCH_JSON",
    help="measure nothing: render --docs from an earlier --out JSON",
)
@click.option("--quick", is_flag=True, help="fewer presets and repeats (a minute)")
@click.option("--reproduce", "with_reproduce", is_flag=True, help="also time one `vtfic reproduce`")
@click.option("--repeats", type=click.IntRange(1, 100), default=None, help="repeats per figure (median)")
@click.option("--sweeps", is_flag=True, help="also time a 10⁴-run sweep (local and Ray) and a 200-trial tune (minutes)")
@click.option(
    "--hw-realtime",
    "hw_realtime_s",
    type=click.FloatRange(1, 3600),
    default=None,
    metavar="SECONDS",
    help="also run SECONDS of real time against the fake hardware, with SCHED_FIFO and without",
)
@click.option(
    "--soak",
    "soak_minutes",
    type=click.FloatRange(1, 24 * 60),
    default=None,
    metavar="MINUTES",
    help="only the soak: MINUTES of real time against the fake hardware over a link with random loss, "
    "reordering, duplicates and stalls (docs/hardware.md)",
)
def bench(
    out: Path | None,
    docs: Path | None,
    from_json: Path | None,
    quick: bool,
    with_reproduce: bool,
    repeats: int | None,
    sweeps: bool,
    hw_realtime_s: float | None,
    soak_minutes: float | None,
) -> None:
    """Benchmark: controller steps, real-time factors, batches, MuJoCo, peers (medians, side by side)."""
    if soak_minutes is not None:
        from .bench import machine
        from .hw.soak import soak

        res = {"machine": machine(), "soak": soak(soak_minutes, echo=lambda line: click.echo(line, err=True))}
        click.echo(json.dumps(res, indent=1))
        if out is not None:
            write_json(out, res)
        return
    from . import bench as b

    if from_json is not None:
        if docs is None:
            raise ConfigError("bench: --from BENCH_JSON renders --docs PAGE_MD; give --docs")
        try:
            res = json.loads(from_json.read_text())
        except ValueError as exc:
            raise ConfigError(f"bench: --from = {str(from_json)!r}: not a bench JSON ({exc})") from None
    else:
        res = b.run(out, quick, with_reproduce, repeats, echo=click.echo, sweeps=sweeps, hw_realtime_s=hw_realtime_s)
    if docs is not None:
        write_atomic(docs, b.markdown(res))
        click.echo(f"bench: {docs} written")


@main.command()
@click.option("--out", type=click.Path(path_type=Path), required=True, help="leaderboard directory (resumable)")
@click.option("--plant", type=click.Choice(["hexapod", "mujoco", "both"]), default="hexapod", show_default=True)
@click.option("--fast", is_flag=True, help="fewer speeds, road classes, seeds and random terrains")
@click.option(
    "--preset",
    "presets",
    multiple=True,
    metavar="NAME",
    help="rank these built-in presets only (repeatable; ic, the score's reference, always runs)",
)
@click.option(
    "--controller",
    "controllers",
    multiple=True,
    metavar="NAME",
    help="also rank this controller (repeatable): an installed one, module:Class or file.py:Class "
    "(docs/controllers.md)",
)
@_WORKERS
@click.option("--quiet", is_flag=True, help="no progress")
def leaderboard(
    out: Path,
    plant: str,
    fast: bool,
    presets: tuple[str, ...],
    controllers: tuple[str, ...],
    workers: int | None,
    quiet: bool,
) -> None:
    """Every preset (and any --controller) on the leaderboard's terrains, ranked (docs/leaderboard.md)."""
    from . import leaderboard as lb
    from .control import api

    plants = ("hexapod", "mujoco") if plant == "both" else (plant,)
    for name in presets:
        if not api.find(name).builtin:
            raise ConfigError(f"--preset {name!r}: not a built-in preset (name a controller with --controller)")
    named = tuple(dict.fromkeys(("ic",) + presets)) if presets else lb.PRESETS
    extra = tuple(api.canonical(name) for name in controllers)
    for name in extra:
        api.find(name)  # a bad name: one line, before anything runs
    named += extra
    with _Steps(len(plants) * len(lb.families(fast)), quiet) as steps:
        res = lb.run(
            out, plants, fast, workers, presets=named, progress=lambda msg: steps(msg.replace(" done", " done in 0 s"))
        )
    from .report.leaderboard import markdown

    click.echo(markdown(res))
    click.echo(f"leaderboard in {res.wall_s:.1f} s: {out / 'leaderboard.md'}, {out / 'leaderboard.json'}")


@main.command()
@click.argument("spec", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="tune directory (resumable)")
@click.option("--trials", type=int, default=None, help="trials in all, resumed ones included (default: the spec's)")
@click.option("--workers", type=int, default=1, show_default=True, help="processes (or Ray tasks) sharing the study")
@click.option(
    "--ray",
    "ray_address",
    default=None,
    metavar="auto|HOST:PORT",
    help="run the workers as Ray tasks (they share DIR/study.db: one machine or a shared file system)",
)
@click.option("--quiet", is_flag=True, help="no progress bar")
def tune(spec: Path, out: Path, trials: int | None, workers: int, ray_address: str | None, quiet: bool) -> None:
    """Tune a preset's options with Optuna over SPEC's scenarios (docs/sweeps.md)."""
    from . import tune as tuning

    parsed = tuning.load_spec(spec)
    with _Bar("trial", quiet) as bar:
        res = tuning.run(parsed, out, trials, workers, lambda done, total: bar.show(done, total), ray_address)
    click.echo(
        f"{res['trials']} trials ({res['complete']} complete); best objective {res['best_value']:.6g} "
        f"with {res['best_params']}; {res['wall_s']:.1f} s; report: {out / 'report.md'}"
    )


@main.command()
@click.argument("scenario", required=False)
@click.option("--out", type=click.Path(path_type=Path), required=True, help="result directory (resumable)")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="override a scenario key, as vtfic run's")
@click.option(
    "--option",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="an optimiser setting, a field of vtfic.bound.BoundSettings (docs/bound.md: samples, iterations, passes, "
    "horizon_ms, objective, attitude_weight, …), e.g. samples=96; repeatable",
)
@click.option("--standard", is_flag=True, help="the bounds the leaderboard uses, instead of SCENARIO")
@click.option("--threads", type=int, default=None, help="MuJoCo rollout threads (default: every core)")
@click.option("--quiet", is_flag=True, help="no progress bar")
def bound(
    scenario: str | None,
    out: Path,
    sets: tuple[str, ...],
    options: tuple[str, ...],
    standard: bool,
    threads: int | None,
    quiet: bool,
) -> None:
    """The MuJoCo bound: the best foot-force deviation a clairvoyant optimiser finds on SCENARIO (docs/bound.md)."""
    from . import bound as bounds
    from .sim.scenario import load_scenario, parse_set
    from .validation import merge, validated

    if standard == (scenario is not None):
        raise ConfigError("vtfic bound: name a SCENARIO or give --standard (not both)")
    if standard and sets:
        raise ConfigError("vtfic bound --standard: its scenarios are fixed; --set goes with a SCENARIO")
    changes: dict = {}
    for o in options:
        changes = merge(changes, parse_set(o))
    settings = validated(bounds.BoundSettings, changes, "bound")
    with _Bar("%", quiet) as bar:
        if standard:
            table = bounds.standard(out, settings, threads, lambda label, done: bar.show(int(done * 100), 100))
        else:
            sc = load_scenario(cast(str, scenario), sets)  # given: checked above
            table = {sc.name: bounds.optimise(sc, settings, out, threads, lambda done: bar.show(int(done * 100), 100))}
    for label, res in table.items():
        b, w = res["bound"], res["warm_start"]
        rm = ", ".join(
            f"{ph} {b['dev_f_RM_N'][ph]:.1f} N ({w['dev_f_RM_N'][ph]:.1f})"
            for ph in b["dev_f_RM_N"]
            if b["dev_f_RM_N"][ph] is not None  # a phase the run does not reach
        )
        click.echo(
            f"bound {label} at {res['speed']:g} m/s: dev_f mean {b['dev_f_mean_N']:.1f} N "
            f"({res['settings']['warm_start']}: {w['dev_f_mean_N']:.1f}); RM {rm}; "
            f"replay match {res['replay_match']:.1e}; {res['wall_s']:.0f} s"
            + ("" if res["improved"] else "; the search ended above its warm start, which is the bound here")
        )
    click.echo(f"results: {out}")


@main.command()
@click.argument("spec", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="sweep directory (resumable)")
@click.option("--workers", type=int, default=None, help="processes (local) or CPUs (--ray auto); default: every core")
@click.option(
    "--ray",
    "ray_address",
    default=None,
    metavar="auto|HOST:PORT",
    help="run the chunks on Ray: auto starts a local instance on 127.0.0.1, HOST:PORT joins a cluster",
)
@click.option(
    "--plot",
    "figures",
    multiple=True,
    metavar="METRIC:KEY|METRIC:X:Y|all",
    help="draw a figure (none by default): METRIC against a swept KEY, a heat map of METRIC over two "
    "swept keys, or all: every metric against every swept key; repeatable",
)
@click.option("--quiet", is_flag=True, help="no progress bar")
def sweep(
    spec: Path, out: Path, workers: int | None, ray_address: str | None, figures: tuple[str, ...], quiet: bool
) -> None:
    """Run a sweep SPEC (YAML: scenario, set, grid, random, metrics) into --out; docs/sweeps.md."""
    from . import sweep as sweeps

    parsed = sweeps.load_spec(spec)
    with _Bar("run", quiet) as bar:
        res = sweeps.run(
            parsed, out, workers, ray_address, lambda done, failed, total: bar.show(done, total, failed=failed), figures
        )
    again = f", {res['stale']} made by other code done again" if res["stale"] else ""
    click.echo(
        f"{res['runs']} runs ({res['done_before']} from before{again}), {res['failed']} failed, "
        f"{res['wall_s']:.1f} s; table: {out / 'runs.csv'}, summary: {out / 'summary.md'}"
    )
    if res["failed"]:
        sys.exit(1)


if __name__ == "__main__":  # pragma: no cover
    main()
