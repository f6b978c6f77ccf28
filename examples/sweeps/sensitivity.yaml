# RM's force deviation on the single slope against speed and ground stiffness, IC beside vtfic:
#   vtfic sweep examples/sweeps/sensitivity.yaml --out out/sensitivity --plot dev_f.RM.all:speed:plant.k_e
scenario: single-slope
plant: hexapod
grid:
  control.preset: [ic, vtfic]
  speed: [0.5, 1.0, 1.5, 2.0]
  plant.k_e: [2500.0, 5000.0, 10000.0, 20000.0]
metrics: [dev_f.RM.all, dev_f.RM.upslope, dev_f.RM.downslope, max_abs_roll_deg]
chunk: 8
