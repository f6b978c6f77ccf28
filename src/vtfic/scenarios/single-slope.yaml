# The paper's §4.1 single slope, crossed by leg RM (six-leg plant by default; --plant leg for one leg).
name: single-slope
description: >-
  Paper §4.1: slope 0.1 m high, 0.725 m long, 0.3 m wide on RM's track; RM meets it
  at x = 0.57 m and leaves at 1.42 m; M^d = 2, B^d = 500, K^d = 8; b^e = 4000 N·s/m,
  k^e = 5000 N/m (m^e = 66.7 kg on the single leg); F^d = 600 N; ΔF_max = 150 N;
  K = 4.5e-5, m = 3; |Ẋ^c| ≤ 1 m/s.
speed: 1.0            # m/s (the paper runs 0.5, 1, 1.5, 2)
terrain:
  kind: single-slope
  height: 0.1
  length: 0.725
  width: 0.3
  meet_x: 0.57
  leave_x: 1.42
control:
  preset: vtfic
  period_ms: 1.0
  target_force: 600   # N per leg; the hexapod's mass is derived: 6·600/g = 367 kg
run:
  x_start: 0.0        # x of the body centre (RM's foot) at t = 0
  x_end: 2.42         # flat road 2 is 1 m long
