"""vtfic.hw: the path to a real robot (wire protocol first; docs/hardware.md)."""
