name: S11
description: "S2, and adhesion back to good at 6 s: does the torque climb back?"
duration_s: 10.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}, {t: 6.0, law: group1_good}]
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
