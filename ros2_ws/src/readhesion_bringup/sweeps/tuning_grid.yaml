# The thesis controller's main parameters around their tuning rules on S1-S9: the PI gains of
# eq 6.1 (rule: kp = 7.5, ki = 750 for the 10 N m reference magnitude) at half, once and twice
# the rule, and the restore rate (rule 300 N m/s, 0.2 T_rated/s) likewise.
name: tuning_grid
description: "thesis controller: kp x ki x restore rate (0.5, 1, 2 x the rules) on S1-S9"
scenarios: [S1, S2, S3, S4, S5, S6, S7, S8, S9]
controllers: [thesis]
engine: core
grid:
  controller.params.kp: [3.75, 7.5, 15.0]
  controller.params.ki: [375.0, 750.0, 1500.0]
  controller.params.restore_rate: [150.0, 300.0, 600.0]
report:
  heatmap: [controller.params.kp, controller.params.ki]
