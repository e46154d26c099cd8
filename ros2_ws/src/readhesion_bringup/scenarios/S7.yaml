name: S7
description: "poor adhesion (group 1 poor curve) from the start, 10 km/h, 100 pulses/rev axle encoder"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_poor}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
