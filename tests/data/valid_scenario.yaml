name: paper
description: >-
  Four robots whose routes cross and two rectangular obstacles (our reconstruction of Dai et al. 2022;
  the paper's numbers were lost in extraction, so these are ours).
dt: 0.6
horizon: 12
steps: 40
seed: 0
workspace: [-1.0, 7.0, -1.0, 7.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: a1, start: [0.0, 0.0, 0.785], goal: [5.0, 5.0]}
  - {id: a2, start: [5.0, 0.0, 2.356], goal: [0.0, 5.0]}
  - {id: a3, start: [5.0, 5.0, -2.356], goal: [0.0, 0.0]}
  - {id: a4, start: [0.0, 5.0, -0.785], goal: [5.0, 0.0]}
obstacles:
  - {id: O1, vertices: [[1.8, 2.9], [2.6, 2.9], [2.6, 3.6], [1.8, 3.6]]}
  - {id: O2, vertices: [[3.0, 1.2], [3.7, 1.2], [3.7, 1.9], [3.0, 1.9]]}
communication: complete
controller:
  method: robust
  d_min: 0.05
