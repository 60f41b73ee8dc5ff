name: swap
description: >-
  Head-on swap in a corridor: two robots trade places between two long walls 2.4 m apart, sampled at
  dt = 0.2 s (N = 36: a 7.2 s horizon) with the disturbance per second of paper; at dt = 0.6 s the margins
  that keep the bodies apart between samples (0.49 m per body) would not fit the corridor.
dt: 0.2
horizon: 36
steps: 60
seed: 0
workspace: [-3.5, 3.5, -1.6, 1.6]
disturbance: {position: 0.0016667, heading: 0.00066667}   # paper's per second
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: left, start: [-2.8, 0.05, 0.0], goal: [2.8, 0.0]}
  - {id: right, start: [2.8, -0.05, 3.1416], goal: [-2.8, 0.0]}
obstacles:
  - {id: wall_south, vertices: [[-2.0, -1.6], [2.0, -1.6], [2.0, -1.2], [-2.0, -1.2]]}
  - {id: wall_north, vertices: [[-2.0, 1.2], [2.0, 1.2], [2.0, 1.6], [-2.0, 1.6]]}
communication: complete
