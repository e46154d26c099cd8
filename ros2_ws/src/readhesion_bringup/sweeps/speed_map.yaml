# Where detection and control stop working: S2's sudden drop from 5 to 160 km/h, with a 60, 100
# or 200 pulses/rev encoder on the axle or on the motor shaft (4x the pulses per wheel turn),
# on a 40, 60 or 80 Hz axle; thesis controller, thresholds calibrated per sensor and speed.
name: speed_map
description: "S2 at 5-160 km/h x 60/100/200 pulses/rev x axle/motor mounting x 40/60/80 Hz, thesis controller"
scenarios: [S2]
controllers: [thesis]
engine: core
grid:
  initial_speed_kmh: [5, 10, 20, 40, 60, 80, 100, 120, 140, 160]
  speed_sensor.pulses_per_rev: [60, 100, 200]
  speed_sensor.mounting: [axle, motor]
  wheelset.natural_frequency_hz: [40, 60, 80]
report:
  kpis: [detection_latency_s, peak_creepage, recovery_time_s, traction_loss_vs_ideal, false_alarms, detector_threshold_Nm]
  heatmap: [speed_sensor.pulses_per_rev, initial_speed_kmh]
