"""Terrain profiles: height, slope and curvature at any x, and the phases of a run."""

from .profiles import CosineBump, FilletedPolyline, Flat, Phase, Profile, paper_single_slope, ridge, trapezoid

__all__ = ["CosineBump", "FilletedPolyline", "Flat", "Phase", "Profile", "paper_single_slope", "ridge", "trapezoid"]
