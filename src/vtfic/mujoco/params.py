"""Parameters of the MuJoCo backend (no MuJoCo import: scenarios validate them without the extra).

The one source of the backend's defaults; ``docs/mujoco.md`` explains each choice.
"""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from ..kinematics import StewartGeometry
from ..validation import Params, field


class ServoParams(Params):
    """Cylinder position control (one per strut, 36 in all).

    ``pd``: MuJoCo position actuator ``f = kp·(ℓ_ref − ℓ) + kv·(ℓ̇_ref − ℓ̇)`` (the
    velocity set-point enters as a lead on the position set-point), computed inside
    the physics step, so its damping is integrated implicitly.  ``adrc``: linear
    active disturbance rejection control in Python at the control period — an
    extended state observer of bandwidth ``observer_ratio·bandwidth_hz`` estimating
    length, rate and total disturbance, and a PD on the estimate with closed-loop
    bandwidth ``bandwidth_hz`` (the paper's cylinders run an ADRC).
    """

    kind: Literal["pd", "adrc"] = field("pd", doc="cylinder servo")
    kp: float = field(3.0e6, unit="N/m", gt=0, le=1e9, doc="pd: position gain")
    kv: float = field(1.7e4, unit="N·s/m", ge=0, le=1e8, doc="pd: velocity gain")
    bandwidth_hz: float = field(15.0, unit="Hz", gt=0, le=200, doc="adrc: closed-loop bandwidth ω_c/2π")
    observer_ratio: float = field(5.0, unit="-", ge=1, le=20, doc="adrc: ω_o / ω_c")
    effective_mass: float = field(
        35.0, unit="kg", gt=0, le=1e4, doc="adrc: b0 = 1/m, the mass one strut moves (armature + its share of the load)"
    )
    force_limit: float = field(6000.0, unit="N", gt=0, le=1e6, doc="cylinder force limit")


class MujocoParams(Params):
    """The MuJoCo robot: legs, soft ground, wheels, solver settings.

    ``legs = 'tendon'`` (default): the plate floats on six massless tendon struts
    (the struts' mass lumped half into the body, half into the plate); no closure
    error.  ``legs = 'closed'``: each strut is a body chain (universal joint,
    actuated slide, ball) closed on the lower plate by ``connect`` equalities — the
    mechanism itself, with the struts' mass and the loop's compliance.  The tendon
    legs are the default because their step is ≈ 1.5× cheaper (no closure
    constraints) and they have no closure error; both stand at m·g/6 per wheel and
    agree with each other on the single slope (the report's leg-model table,
    docs/mujoco.md).
    """

    legs: Literal["closed", "tendon"] = field("tendon", doc="leg model")
    geometry: StewartGeometry = StewartGeometry()
    servo: ServoParams = ServoParams()
    closure_solref: float = field(0.002, unit="s", ge=0.001, le=0.1, doc="connect equality time constant")
    contact_solref: float = field(0.004, unit="s", ge=0.001, le=0.1, doc="wheel–ground contact time constant")
    friction: float = field(1.0, unit="-", gt=0, le=5, doc="wheel–ground sliding friction")
    wheel_gain: float = field(300.0, unit="N·m·s/rad", gt=0, le=1e5, doc="wheel velocity actuator gain")
    cylinder_armature: float = field(
        30.0,
        unit="kg",
        ge=0,
        le=1e4,
        doc="reflected inertia of each cylinder's motor and screw along its stroke "
        "(rotor 0.75e-4 kg·m², 10 mm lead: J·(2π/lead)² ≈ 30 kg)",
    )
    housing_mass: float = field(1.2, unit="kg", gt=0, le=100, doc="per cylinder housing")
    rod_mass: float = field(0.8, unit="kg", gt=0, le=100, doc="per cylinder rod")
    plate_mass: float = field(4.0, unit="kg", gt=0, le=500)
    carrier_mass: float = field(1.0, unit="kg", gt=0, le=100, doc="wheel carrier (below the soft-ground spring)")
    wheel_mass: float = field(3.0, unit="kg", gt=0, le=100)
    wheel_width: float = field(0.08, unit="m", gt=0, le=1)

    @model_validator(mode="after")
    def _fits(self):
        self.geometry.level_depth_range()  # raises on a stroke the anchors cannot reach
        return self
