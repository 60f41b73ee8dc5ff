name: outsider-doorway3
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. The same two rooms and
  1.2 m door as outsider-doorway2, with three robots: two leave the left room, one leaves the right one.
dt: 0.2
horizon: 20
steps: 250
seed: 0
workspace: [0.0, 10.0, 0.0, 6.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: a1, start: [1.5, 2.0, 0.0], goal: [8.5, 4.0]}
  - {id: a2, start: [8.5, 2.0, 3.1416], goal: [1.5, 4.0]}
  - {id: a3, start: [1.0, 4.8, 0.0], goal: [8.8, 1.2]}
obstacles:
  - {id: wall_low, vertices: [[4.85, 0.0], [5.15, 0.0], [5.15, 2.4], [4.85, 2.4]]}
  - {id: wall_high, vertices: [[4.85, 3.6], [5.15, 3.6], [5.15, 6.0], [4.85, 6.0]]}
