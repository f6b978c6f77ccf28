"""Sensors of the plant side that are not the legs' own: the forward terrain sensor (`vtfic.sensors.preview`).

A layer of its own between the leaves and the plants: the plants (which cast its rays) and the controller
side (whose terrain map reads its scans) both import it, and it imports neither.
"""
