# Flat ground at 1 m/s: nothing should happen (false-alarm and rest checks).
name: flat
description: Flat ground, 1 m/s.
speed: 1.0
terrain:
  kind: flat
control:
  preset: vtfic
  target_force: 600
run:
  x_end: 3.0
