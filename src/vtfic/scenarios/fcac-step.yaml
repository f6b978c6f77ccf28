# Figs. 10/11: the contact force follows a 600 N target from zero, flat ground.
name: fcac-step
description: Target 600 N from zero contact force (foot touching the ground), flat ground, at rest.
speed: 0.0
plant:
  kind: leg             # a single-leg experiment
terrain:
  kind: flat
control:
  preset: fcac
  target_force: 600
run:
  duration: 8.0
  initial_contact: touching
