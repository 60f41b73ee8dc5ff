name: crossing
description: >-
  Four-way crossing without obstacles: four robots drive through the centre to the opposite side.
dt: 0.6
horizon: 12
steps: 35
seed: 0
workspace: [-3.5, 3.5, -3.5, 3.5]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: east, start: [-2.5, 0.1, 0.0], goal: [2.5, 0.0]}
  - {id: north, start: [0.0, -2.5, 1.5708], goal: [-0.1, 2.5]}
  - {id: west, start: [2.5, -0.1, 3.1416], goal: [-2.5, 0.0]}
  - {id: south, start: [0.1, 2.5, -1.5708], goal: [0.0, -2.5]}
communication: complete
