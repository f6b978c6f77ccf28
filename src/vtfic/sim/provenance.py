"""Where each resolved value comes from: ``vtfic resolve SCENARIO [--plant …] [--controller …] [--set …]``.

The configuration a run uses is the scenario (a built-in or a YAML file, then ``--set`` and the command's
options), the controller's preset or its own ``Params``, the safety stack's parameters derived from the
plant (period, target, leg spacing, stroke, the body monitor's equations, the contact model), and the
facts of the built plant (its body inertia, leg mass and contact depth; MuJoCo computes them from its
model).  `explain` resolves it exactly as a run does (`vtfic.sim.scenario.build`) and gives
every leaf value with one of these sources:

``user``
    a ``--set`` key, ``--controller`` or ``--plant``;
``scenario``
    written in the scenario (a field the scenario model was given: pydantic's ``model_fields_set``);
``preset <name>``
    the controller preset's options (`vtfic.control.presets.PRESET_OPTIONS`);
``plant``
    derived from the scenario's plant section by `controller_params`;
``plant facts``
    taken from the built plant by `controller_for`;
``controller level``
    a velocity-level controller of the API turns the stack's attitude correction off;
``default``
    the model's default.
"""

from __future__ import annotations

from typing import Any

import yaml
from pydantic import BaseModel

from ..control import PRESET_OPTIONS, ControllerParams
from ..validation import flat
from .scenario import PLANT_FACT_KEYS, build, load_scenario, resolve


def given(model: BaseModel, prefix: str = "") -> set[str]:
    """The dotted keys a model was given (``model_fields_set``, recursively; a dict field's keys too)."""
    out: set[str] = set()
    for name in model.model_fields_set:
        key = f"{prefix}.{name}" if prefix else name
        value = getattr(model, name)
        out.add(key)
        if isinstance(value, BaseModel):
            out |= given(value, key)
        elif isinstance(value, dict):
            out |= set(flat(value, key))
    return out


def _under(key: str, keys: set[str]) -> bool:
    """Whether ``key`` or one of its parents is in ``keys``."""
    parts = key.split(".")
    return any(".".join(parts[:i]) in keys for i in range(1, len(parts) + 1))


def explain(
    source: str, sets: tuple[str, ...] = (), controller: str | None = None, plant: str | None = None
) -> dict[str, dict[str, tuple[Any, str]]]:
    """The resolved configuration of a run of ``source`` with these overrides, by section, each leaf
    ``(value, source)``: ``scenario`` (the validated scenario), ``controller`` (the safety stack's and the
    built-in chain's `ControllerParams`), ``options`` (a controller of the API's own ``Params``) and
    ``resolved`` (what the run derives: ground, mass, duration, backend, the plant's facts)."""
    overrides: dict[str, Any] = {"control": {"preset": controller}} if controller else {}
    written = load_scenario(source)
    sc = load_scenario(source, sets, **overrides)
    if plant is not None:
        sc = sc.with_plant(plant)
    user = {s.partition("=")[0].strip() for s in sets}
    user |= {"control.preset"} if controller else set()
    user |= {"plant.kind"} if plant is not None else set()
    user = {"control.preset" if k == "control.controller" else k for k in user}
    in_file = given(written)

    def scenario_source(key: str) -> str:
        if _under(key, user):
            return "user"
        return "scenario" if key in in_file else "default"

    out: dict[str, dict[str, tuple[Any, str]]] = {}
    out["scenario"] = {k: (v, scenario_source(k)) for k, v in flat(sc.model_dump(mode="json")).items()}

    ref = sc.control.controller
    before = resolve(sc)  # the stack's parameters from the scenario alone
    built = build(sc)  # … completed by the built plant's facts, as a run has them
    after = built.resolved
    final = flat(after.params.model_dump(mode="json"))
    first = flat(before.params.model_dump(mode="json"))
    defaults = flat(ControllerParams().model_dump(mode="json"))
    name = sc.stack_preset()
    preset_keys = set(flat(PRESET_OPTIONS[name]))
    stack_options = set(
        flat({k: v for k, v in sc.control.options.items() if ref.builtin or k not in ref.cls.Params.model_fields})
    )
    from_plant = {
        "period": "control.period_ms",
        "target_force": "control.target_force",
        "geometry.spacing": "plant.spacing",
    }
    filled = {
        f"{section}.{k}"
        for section, ks in PLANT_FACT_KEYS.items()
        for k in ks
        if (section != "attitude.lqr" or after.params.attitude.lqr.enabled) and sc.plant.kind != "leg"
    }
    rows: dict[str, tuple[Any, str]] = {}
    for key, value in final.items():
        if value != first.get(key) or (key in filled and not _under(key, stack_options)):
            why = "plant facts"
        elif _under(key, stack_options):
            why = scenario_source(f"control.options.{key}")
        elif key == "attitude.enabled" and not ref.builtin and ref.level == "velocity":
            why = "controller level"
        elif key in from_plant:
            why = f"{scenario_source(from_plant[key])} ({from_plant[key]})"
        elif _under(key, preset_keys):
            why = f"preset {name}"
        elif value != defaults.get(key):
            why = "plant"
        else:
            why = "default"
        rows[key] = (value, why)
    out["controller"] = rows
    if not ref.builtin:
        own = sc.controller_options()
        out["options"] = {
            k: (v, scenario_source(f"control.options.{k}") if k in given(own) else "default")
            for k, v in flat(own.model_dump(mode="json")).items()
        }
    ps = sc.plant
    bp = built.plant
    facts = {
        "k_e": (
            after.k_e,
            "terrain" if getattr(after.terrain.ground, "k_e", None) is not None else scenario_source("plant.k_e"),
        ),
        "b_e": (
            after.b_e,
            "terrain" if getattr(after.terrain.ground, "b_e", None) is not None else scenario_source("plant.b_e"),
        ),
        "mass": (after.mass, scenario_source("plant.mass") if ps.mass is not None else "6·F^d/g"),
        "duration": (after.duration, "run.duration" if sc.run.duration is not None else "run.x_end / speed"),
        "backend": (after.backend, "run.backend or VTFIC_BACKEND"),
        "body_inertia": (list(bp.body_inertia) if bp.body_inertia else None, "plant facts"),
        "leg_mass": (bp.leg_mass, "plant facts"),
        "contact_depth": (bp.contact_depth, "plant facts"),
    }
    out["resolved"] = facts
    bp.close()
    return out


def to_yaml(sections: dict[str, dict[str, tuple[Any, str]]]) -> str:
    """The sections as YAML, one dotted key per line with its source as a comment (``key: value  # source``);
    parsed back, it gives the values alone."""
    lines = ["# vtfic resolve: every value a run uses, with where it comes from (docs/scenarios.md)"]
    for section, rows in sections.items():
        lines.append(f"{section}:")
        width = max((len(k) for k in rows), default=0)
        for key, (value, why) in rows.items():
            text = yaml.safe_dump(value, default_flow_style=True, width=10**6, allow_unicode=True).strip()
            text = text.removesuffix("\n...").removesuffix("...").strip()
            lines.append(f"  {key + ':':{width + 1}} {text}  # {why}")
    return "\n".join(lines) + "\n"
