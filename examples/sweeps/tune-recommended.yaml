# How the `recommended` preset's values were chosen (docs/controller.md): the paper's scenarios only, at
# the paper's speeds (Table 2: the single slope at 1 and 2 m/s; Table 4: the multi-slope course; the
# muddy road), each on both robots, and checked on speeds and terrains it never saw:
#   vtfic tune examples/sweeps/tune-recommended.yaml --out out/tune-recommended --workers 2
scenarios:
  - {scenario: single-slope, set: {speed: 1.0}}
  - {scenario: single-slope, set: {speed: 2.0}}
  - multi-slope
  - muddy-road
grid: {plant.kind: [hexapod, mujoco]}     # one preset for both robots: every trial runs on each
controller: recommended
params:
  impedance.M_d: {uniform: [0.3, 2.0]}
  fdfe.dob.omega: {uniform: [150, 1300]}
  fdfe.dob.zeta: {uniform: [0.4, 1.5]}
  fcac.K: {uniform: [0.0, 1.0e-4]}
objective: mean(dev_f.RM.*) + mean(dev_f.*.all)    # RM's phases (Table 2) and the six legs' mean
constraints: [max_abs_roll_deg < 5, guard_trips == 0]
validate:
  - {scenario: single-slope, set: {speed: 1.5}}
  - {scenario: iso8608-road, set: {speed: 1.5, terrain.road_class: D}}
  - {scenario: multi-slope, set: {speed: 1.5}}
trials: 100
