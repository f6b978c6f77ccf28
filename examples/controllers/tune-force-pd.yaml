# Tune ForcePD's gains with Optuna, each over the range its Params declare (docs/controllers.md):
#   vtfic tune examples/controllers/tune-force-pd.yaml --out out/tune-force-pd
scenarios: [multi-slope]
plant: hexapod
set: {run.x_end: 1.5}
controller: force_pd.py:ForcePD                 # relative to this file
params:
  k_pitch: {range: [uniform]}
  d_pitch: {range: [uniform]}
  k_roll: {range: [uniform]}
objective: mean(dev_f.*.all) + 50 * max_abs_pitch_deg
constraints: [guard_trips == 0]
trials: 8
