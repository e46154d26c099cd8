name: S2_60ppr
description: "S2 variant: 60 pulses/rev axle encoder (pulse timing, method 3)"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
speed_sensor: {type: encoder, pulses_per_rev: 60, mounting: axle, method: 3}
controller: {name: peak_seeking}
