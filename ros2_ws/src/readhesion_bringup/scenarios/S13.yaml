name: S13
description: "the sudden drop of S2 at 100 km/h (group 1 good then poor at 4 s, 100 pulses/rev axle encoder)"
duration_s: 8.0
initial_speed_kmh: 100
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
