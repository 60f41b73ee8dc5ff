name: swap
description: >-
  Head-on swap in a corridor: two robots trade places between two long walls.
dt: 0.6
horizon: 12
steps: 35
seed: 0
workspace: [-3.5, 3.5, -1.2, 1.2]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: left, start: [-2.8, 0.05, 0.0], goal: [2.8, 0.0]}
  - {id: right, start: [2.8, -0.05, 3.1416], goal: [-2.8, 0.0]}
obstacles:
  - {id: wall_south, vertices: [[-2.0, -1.2], [2.0, -1.2], [2.0, -0.8], [-2.0, -0.8]]}
  - {id: wall_north, vertices: [[-2.0, 0.8], [2.0, 0.8], [2.0, 1.2], [-2.0, 1.2]]}
communication: complete
