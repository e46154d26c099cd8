name: S12
description: "S2 with a run of poor patches (wet leaves): poor for 0.3-1 s, good for 1-3 s between, from 4 s, seeded"
duration_s: 12.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: {patches: {good: group1_good, poor: group1_poor, first_s: 4.0, until_s: 11.0, gap_s: [1.0, 3.0], poor_s: [0.3, 1.0], seed: 12}}
speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
controller: {name: peak_seeking}
