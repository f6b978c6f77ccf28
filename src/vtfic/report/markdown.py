"""The Markdown pieces every report section shares: a table cell, a table, and the plants' descriptions."""

from __future__ import annotations


def cell_text(x, fmt: str = ".1f") -> str:
    """A table cell: None → "—", bools → yes/no, numbers with ``fmt`` (large ones in %g)."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) >= 1e4 else format(x, fmt)
    return str(x)


def _cell(c) -> str:
    text = cell_text(c) if not isinstance(c, str) else c
    return text.replace("|", "\\|")  # a literal pipe must not split the Markdown row


def table(header: list[str], rows: list[list]) -> str:
    """A Markdown table: cells as `cell_text` gives them (strings as they are), pipes escaped."""
    out = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


#: why ``vtfic-paper``'s rows in the controller tables show no runaway: the safety layer wraps the literal law
#: as it wraps every controller (docs/faults.md, target check)
LITERAL_IN_THE_SAFETY_LAYER = (
    "`vtfic-paper` runs inside the safety layer, as every controller does: its literal law's targets run away "
    "(10⁹ N within a period), and the target check (`safety.target_limit`, 10⁶ N) hands each leg to IC's law "
    "in that period, so its rows show IC's law (with a period of the literal law at each hand-back), not the "
    "runaway. The law's own failure is in the section on the paper-literal FDFE (one leg, the check off)."
)


#: six-leg plant → (figure-name prefix, the description the six-leg sections open with)
PLANT_TEXT = {
    "hexapod": (
        "",
        "Reduced-order hexapod (l = 1.2 m, m = 6·F^d/g = 367 kg, I_roll = 70, I_pitch = 125 kg·m², "
        "spring-damper contact k^e = 5000 N/m, b^e = 4000 N·s/m, 50 Hz leg actuators, attitude control)",
    ),
    "mujoco": (
        "mj_",
        "MuJoCo robot (docs/mujoco.md: six inverted Stewart legs of six cylinders, tendon struts, "
        "PD cylinder servos, soft ground as a passive k^e/b^e slide per wheel, wheels driven at v0, "
        "same controller and attitude control)",
    ),
}


def plant_title(plant: str) -> str:
    """A six-leg section's heading start: "MuJoCo" or "Six-leg robot"."""
    return "MuJoCo" if plant == "mujoco" else "Six-leg robot"
