name: S1
description: "60 Hz axle, 10 km/h, curve group 1 good then poor at 4 s (sudden drop), ideal speed sensor"
duration_s: 8.0
initial_speed_kmh: 10
wheelset: {model: lumped, natural_frequency_hz: 60}
contact:
  both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
speed_sensor: {type: ideal}
controller: {name: peak_seeking}
