"""Six-leg geometry for the plants and terrains (defined once, in :mod:`vtfic.control.geometry`)."""

from __future__ import annotations

from ..control.geometry import DEFAULT_SPACING, LEGS, Q_ALPHA, Q_BETA, leg_positions

__all__ = ["DEFAULT_SPACING", "LEGS", "Q_ALPHA", "Q_BETA", "leg_positions", "track_y"]


def track_y(leg: str, spacing: float = DEFAULT_SPACING) -> float:
    """Lateral position [m] of one leg's track."""
    return float(leg_positions(spacing)[1][LEGS.index(leg)])
