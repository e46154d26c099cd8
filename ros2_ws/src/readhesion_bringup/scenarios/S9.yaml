name: S9
description: "S2 on the comprehensive (lateral/yaw) wheelset model with lateral track irregularity"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: comprehensive, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
track: {irregularity: true, seed: 1}
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
