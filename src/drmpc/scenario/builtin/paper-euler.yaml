name: paper-euler
description: >-
  The paper scenario as the paper models it, for the reproduction of its comparison: the forward-Euler
  prediction model and an Euler plant, guarantees at the sampling instants only (no inter-sample margin).
  Its guarantees hold for that discrete model, not for a real unicycle: use paper for a robot.
dt: 0.6
horizon: 12
steps: 40
seed: 0
workspace: [-1.0, 5.5, -1.0, 5.5]
disturbance: {position: 0.005, heading: 0.002}
plant: {integrator: euler}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: a1, start: [0.0, 0.0, 0.785], goal: [4.5, 4.5]}
  - {id: a2, start: [4.5, 0.0, 2.356], goal: [0.0, 4.5]}
  - {id: a3, start: [4.5, 4.5, -2.356], goal: [0.0, 0.0]}
  - {id: a4, start: [0.0, 4.5, -0.785], goal: [4.5, 0.0]}
obstacles:
  - {id: O1, vertices: [[1.1, 2.7], [1.9, 2.7], [1.9, 3.2], [1.1, 3.2]]}
  - {id: O2, vertices: [[2.6, 1.3], [3.4, 1.3], [3.4, 1.8], [2.6, 1.8]]}
communication: complete
controller:
  method: robust
  model: euler
  intersample: false
  d_min: 0.05
  weights: {Q: 1.0, R: [0.1, 0.1], P: auto}
  compatibility: auto
  terminal: auto
