name: S5
description: "S2 with curve group 2 (good then poor at 4 s)"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group2_good}, {t: 4.0, law: group2_poor}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
