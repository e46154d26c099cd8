name: S14
description: "adhesion declining from good to poor over 3 s (group 1, linear blend from 4 s to 7 s; no sudden drop)"
duration_s: 10.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor, ramp_s: 3.0}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
