# ISO 8608 random road (class and seed overridable: --set terrain.road_class=D --set seed=3).
name: iso8608-road
description: ISO 8608 class C random road, correlated tracks, 1 m/s.
seed: 1
speed: 1.0
terrain:
  kind: iso8608
  road_class: C
control:
  preset: vtfic
  target_force: 600
run:
  x_end: 6.0
