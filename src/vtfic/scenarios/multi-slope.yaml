# The paper's §4.2 multi-slope course (claims C10, C11): speed bumps on RM, RF and LM's tracks.
name: multi-slope
description: >-
  Speed bumps 12 cm / 7 cm high, 42 cm wide, 82 cm long; RM, RF, LM meet them at
  x = 0.4, 1.56, 2.38 m, top at 0.84, 2.0, 2.82 m, flat again at 1.28, 2.44, 3.26 m;
  F^d = 650 N; 1 m/s.
speed: 1.0
terrain:
  kind: multi-slope
control:
  preset: vtfic
  target_force: 650
run:
  x_start: 0.0
  x_end: 3.8
