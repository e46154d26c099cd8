# False alarms where nothing slips: S10 (comprehensive model with track input, high adhesion
# throughout, 8 s) and S2 cut at its adhesion drop (the 4 s before it), every controller, over
# 100 seeds of the track irregularity and of the encoder's faults.
# Encoder faults (the thesis gives none): a random per-tooth pitch error of 1 % of the tooth
# spacing (2 pi / 100 rad x 0.01 = 6.3e-4 rad rms, a tenth of the emulator's spacing/10 bound)
# and 2 us rms edge jitter (a fifth of the 10 us capture clock).
name: false_alarms
description: "false alarms without slip: S10 and S2 before its drop, 100 seeds of track and encoder faults, every controller"
scenarios:
  - S10
  - {scenario: S2, label: S2_before_drop, set: {duration_s: 4.0}}
controllers: all
engine: core
keep: kpis
set:
  speed_sensor.pitch_error_rms_rad: 6.3e-4
  speed_sensor.jitter_rms_s: 2.0e-6
seeds: {count: 100, start: 0, fields: [seed, track.seed]}
report:
  kpis: [false_alarms, detector_false_alarms, detections_after_event, peak_torsional_torque_Nm]
