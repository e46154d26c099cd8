name: S4
description: "S2 with an 80 Hz axle"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 80}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
