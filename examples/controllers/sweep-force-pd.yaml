# ForcePD's pitch gains over the ranges its Params declare, on the speed bumps (docs/controllers.md):
#   vtfic sweep examples/controllers/sweep-force-pd.yaml --out out/sweep-force-pd
scenario: multi-slope
plant: hexapod
set:
  control.controller: force_pd.py:ForcePD     # relative to this file
  run.x_end: 1.5
grid:
  speed: [1.0, 1.5]
random:
  samples: 4
  seed: 0
  params:
    control.options.k_pitch: {range: [uniform]}     # the field's own range, [0, 1e5] N·m/rad
    control.options.d_pitch: {range: [uniform]}
metrics: [dev_f.RM.all, max_abs_pitch_deg, guard_trips]
