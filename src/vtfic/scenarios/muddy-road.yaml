# Figs. 13–14: soft ground with small stones at random (seeded) positions; event trigger on/off.
name: muddy-road
description: Soft ground (k^e = 2500 N/m, b^e = 2000 N·s/m) with small stones 5–15 mm high, 10–25 cm long, 1 m/s.
seed: 7
speed: 1.0
terrain:
  kind: muddy-road
control:
  preset: vtfic
  target_force: 600
  options:
    fdfe:
      contact: {k_e: 2500, b_e: 2000}   # the controller knows the soft ground
run:
  x_end: 3.5
