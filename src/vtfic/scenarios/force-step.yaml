# Flat ground, permanent contact: the target force is stepped by `delta` at `time`.
name: force-step
description: Flat ground, settled at 600 N, target stepped by +100 N at t = 0.5 s.
speed: 0.0
plant:
  kind: leg             # a single-leg experiment
  contact_model: P2
terrain:
  kind: flat
control:
  preset: ic
  target_force: 600
run:
  duration: 4.0
target_steps:
  - time: 0.5
    delta: 100.0
