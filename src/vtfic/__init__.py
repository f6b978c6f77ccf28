"""vtfic — variable target force impedance control for wheel-legged robots."""

__version__ = "0.1.0"
