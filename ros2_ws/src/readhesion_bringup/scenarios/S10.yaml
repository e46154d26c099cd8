name: S10
description: "no adhesion change (high adhesion throughout), switched PWM, encoder, track input; counts false alarms"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: comprehensive, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}]
track: {irregularity: true, seed: 2}
drive: {inverter: switched}
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
