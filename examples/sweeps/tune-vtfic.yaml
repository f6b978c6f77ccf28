# Tune the vtfic preset's estimator on two courses, and check the result on a speed it never saw:
#   vtfic tune examples/sweeps/tune-vtfic.yaml --out out/tune-vtfic
scenarios: [single-slope, multi-slope]
plant: hexapod
controller: vtfic
params:
  fdfe.trigger.delta_f_max: {uniform: [50, 300]}
  fdfe.trigger.window: {uniform: [0.005, 0.1]}
  fdfe.predictor.forgetting: {uniform: [0.95, 0.9999]}
objective: mean(dev_f.*.all) + 50 * max_abs_roll_deg
constraints: [max_abs_roll_deg < 5, guard_trips == 0]
validate: [{scenario: single-slope, set: {speed: 1.75}}, {scenario: multi-slope, set: {speed: 1.5}}]
trials: 100
