"""The reliability experiments' tables: `Faults` (results key ``faults``, ``vtfic experiment faults``)
and `Redundancy` (results key ``redundancy``, ``mujoco_redundancy`` on MuJoCo: the body monitor).

Every run is the single slope at 1 m/s (``docs/faults.md``, ``docs/redundancy.md``).  Mappings are keyed by
data only: a fault case's name, a preset, a leg (``LF`` … ``RF``), a residual, a loss rate or a jitter.
"""

from __future__ import annotations

from ..metrics import MonitorCounts
from . import Table

# -- the faults experiment -----------------------------------------------------------------------------------


class RunRow(Table):
    """One run's figures over the whole run: the fault-free ``baseline`` row, and the start of every
    `FaultRow`."""

    #: commands that were NaN or ±inf before the output guard
    non_finite_commands: int
    #: logged commands beyond the velocity limit [m/s] or the stroke [m]
    commands_beyond_limits: int
    #: output-guard trips, every kind summed
    guard_trips: int
    #: mode changes the supervisor logged
    mode_changes: int
    #: peak |roll| [deg]
    max_abs_roll_deg: float
    #: peak |pitch| [deg]
    max_abs_pitch_deg: float
    #: dev_f of RM (the faulty leg), RMS deviation of its contact force from the target [N]
    dev_f_RM_N: float | None
    #: samples a fault changed
    faults_injected: int
    #: leg → its dev_f [N]
    dev_f_N: dict[str, float]
    #: RMS roll [deg]
    dev_roll_deg: float | None
    #: the run reached its end (a run that raised has no row)
    completed: bool


class Detection(Table):
    """How the supervisor saw one fault (`vtfic.experiments.faults.detection`)."""

    #: first rejected sample or mode change of the faulty leg (every leg for a robot-wide fault) after onset
    #: [s]; None: never detected
    latency_s: float | None
    #: from the fault's end back to ``vtfic`` [s]: 0 if it never left it, None if it never came back
    recovery_s: float | None
    #: the faulty leg left ``vtfic`` at some time
    degraded: bool
    #: the worst mode of any leg over the run, an index of `vtfic.interfaces.MODE_NAMES`
    max_mode: int
    #: what the first mode change after onset blames: a leg, ``IMU``, ``robot`` (robot-wide) or ``—`` (none)
    named: str


class FaultRow(Detection, RunRow):
    """One fault case: the run's figures (`RunRow`), its `Detection`, and the other legs' cost."""

    #: the worst other leg's dev_f over its fault-free dev_f (a ratio); None: no other leg had a dev_f
    others_dev_ratio: float | None
    #: the same from the fault's end to the run's end (the recovery and what follows it), against the
    #: fault-free run over the same window; None: nothing after the fault, or no other leg had a dev_f
    others_dev_ratio_after: float | None


class SweepPoint(Table):
    """One run of the packet-loss or jitter sweep (the link faulty for the whole run)."""

    #: dev_f of RM [N]
    dev_f_RM_N: float | None
    #: RMS roll [deg]
    dev_roll_deg: float | None


class Sweeps(Table):
    """dev_f and roll against the link's quality, per preset (``ic``, ``vtfic``)."""

    #: preset → packet-loss rate (share of packets lost, 0–1) → the run
    packet_loss: dict[str, dict[float, SweepPoint]]
    #: preset → the control period's largest jitter [plant steps of 0.25 ms] → the run; an int, JSON "0"
    jitter: dict[str, dict[int, SweepPoint]]


class SensorDead(Table):
    """RM's force sensor reading 0 N from 0.3 s to the end of the run."""

    #: peak |roll| or |pitch| [deg]
    max_abs_attitude_deg: float
    #: the worst mode of any leg, an index of `vtfic.interfaces.MODE_NAMES`
    worst_mode: int
    #: the worst other leg's dev_f over its fault-free dev_f (a ratio); None: no other leg had a dev_f
    other_legs_dev_ratio: float | None


class SensorFailed(Table):
    """RM's force sensor reading NaN from 0.3 s to the end of the run."""

    #: the run reached its end
    completed: bool
    #: peak |roll| or |pitch| [deg]
    max_abs_attitude_deg: float
    #: other leg → its dev_f over its fault-free dev_f (a ratio); None where the fault-free dev_f is ~0 N
    other_legs_dev_ratio: dict[str, float | None]


class Totals(Table):
    """Sums over every fault case (the baseline left out)."""

    #: fault cases
    cases: int
    #: non-finite commands, all cases
    non_finite_commands: int
    #: commands beyond the velocity or stroke limit, all cases
    commands_beyond_limits: int
    #: every case's run completed
    all_completed: bool


class RejectionFailure(Table):
    """A bad config override the catalogue expected to be rejected with a precise message."""

    #: the override, as ``--set`` takes it
    override: str
    #: ``accepted``, or what the message lacked (and the message)
    problem: str


class ConfigRejection(Table):
    """The config rejection catalogue (`vtfic.experiments.config_cases.CASES`)."""

    #: bad overrides tried
    cases: int
    #: those rejected with a message naming the key, the value or range, and the unit
    rejected_with_key: int
    #: the others
    failures: list[RejectionFailure]


class KillTrial(Table):
    """One ``vtfic run`` killed with SIGKILL."""

    #: when it was killed, after its start [s]
    kill_after_s: float
    #: what `vtfic.sim.results.load_run` found: ``complete``, ``incomplete`` or ``corrupt``
    status: str
    #: why it is not complete ("" when it is)
    reason: str


class KillTest(Table):
    """The SIGKILL test: runs killed at random moments, counted by what they left."""

    #: runs whose results were complete and verified
    complete: int
    #: runs whose directory says they did not finish
    incomplete: int
    #: runs whose files were corrupt (never expected)
    corrupt: int
    #: runs started
    trials: int
    #: one per run
    details: list[KillTrial]


class Faults(Table):
    """The faults experiment (results key ``faults``): every fault case, the link sweeps, RM's sensor dead and
    failed, the totals, the config rejection catalogue and the SIGKILL test."""

    #: case name (``baseline``, ``<kind>@<phase>``, ``RM force sensor failed``, ``RM force sensor dead``) → its
    #: row; the baseline alone is a plain `RunRow`
    cases: dict[str, FaultRow | RunRow]
    sweeps: Sweeps
    sensor_dead: SensorDead
    sensor_failed: SensorFailed
    totals: Totals
    config_rejection: ConfigRejection
    kill_test: KillTest


# -- the redundancy experiment -------------------------------------------------------------------------------


class NoiseLevels(Table):
    """The body monitor's noise levels (``control.options.redundancy.noise_*``): what one unit of each
    residual is."""

    #: heave residual Σ F − m·f_z [N]
    noise_heave: float
    #: pitch residual Σ x·F − I_β·β̈ [N·m]
    noise_pitch: float
    #: roll residual Σ y·F − I_α·α̈ [N·m]
    noise_roll: float
    #: the two attitude residuals, the IMU's angle against its integrated rate [rad]
    noise_attitude: float


class MonitorRow(Table):
    """One run of the redundancy experiment's fault cases: the fault-free ``baseline`` row, and the start of
    every `MonitorFaultRow`."""

    monitor: MonitorCounts
    #: mode changes the supervisor logged
    mode_changes: int
    #: peak |roll| or |pitch| [deg]
    peak_attitude_deg: float | None
    #: output-guard trips, every kind summed
    guard_trips: int


class MonitorFaultRow(MonitorRow):
    """One fault case of the body monitor: when it was seen, what was named, and what it cost."""

    #: from onset to the first mode change for one of the case's reasons [s]; None: never
    latency_s: float | None
    #: what that mode change named: a leg or ``IMU``; None: nothing
    named: str | None
    #: what it should name: the faulty leg or ``IMU``
    expected: str
    #: ``named`` is ``expected``
    isolated: bool
    #: other leg → its dev_f over its fault-free dev_f (a ratio, 3 decimals); legs with ~0 N left out
    other_legs_dev_ratio: dict[str, float | None]
    #: the worst mode any leg reached, a name of `vtfic.interfaces.MODE_NAMES`
    max_mode: str


class FalseDetectionRow(Table):
    """One fault-free run of the false-detection sweep."""

    #: alarms (CUSUM crossings)
    detections: int
    #: the alarms that changed a mode: a reading or the IMU judged wrong, or no candidate found in time (an
    #: alarm whose residual fell back within the isolation window changed nothing)
    acted: int
    #: attitude-envelope activations
    envelope: int
    #: the largest residual [noise levels]
    peak_residual: float
    #: peak |roll| or |pitch| [deg]
    peak_attitude_deg: float | None
    #: mode changes the supervisor logged
    mode_changes: int


class FalseDetections(Table):
    """The fault-free sweep: totals over every run, and each run's row."""

    #: runs
    runs: int
    #: alarms, all runs
    detections: int
    #: alarms that changed a mode, all runs
    acted: int
    #: envelope activations, all runs
    envelope: int
    #: labels of the runs with an alarm, sorted
    runs_with_detections: list[str]
    #: labels of the runs with an envelope activation, sorted
    runs_with_envelope: list[str]
    #: the largest residual of any run [noise levels]
    peak_residual: float
    #: the peak attitude of any run [deg]
    peak_attitude_deg: float | None
    #: run label (scenario, road class and seed, preset, speed [m/s]) → its row
    rows: dict[str, FalseDetectionRow]


class Redundancy(Table):
    """The redundancy experiment (results key ``redundancy``, ``mujoco_redundancy`` on MuJoCo)."""

    #: the six-leg plant: ``hexapod`` or ``mujoco``
    plant: str
    #: the noise levels re-measured over the calibration runs
    calibration: NoiseLevels
    #: case name → its row; the ``baseline`` alone is a plain `MonitorRow`
    cases: dict[str, MonitorFaultRow | MonitorRow]
    false_detections: FalseDetections
