name: outsider-paper-fast
description: >-
  Written from the docs only by someone who had not seen the built-in scene files: the paper's crossing
  (the positions, bodies, limits and obstacles of the built-in `paper`, as `drmpc run paper` writes them
  to scenario.yaml) sampled faster, dt = 0.2 s with N = 20 (a 4 s horizon instead of 7.2 s), for the
  same 24 s of motion.
dt: 0.2
horizon: 20
steps: 120
seed: 0
workspace: [-1.0, 5.5, -1.0, 5.5]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
  a_max: 1.5
  alpha_max: 1.0
agents:
  - {id: a1, start: [0.0, 0.0, 0.785], goal: [4.5, 4.5]}
  - {id: a2, start: [4.5, 0.0, 2.356], goal: [0.0, 4.5]}
  - {id: a3, start: [4.5, 4.5, -2.356], goal: [0.0, 0.0]}
  - {id: a4, start: [0.0, 4.5, -0.785], goal: [4.5, 0.0]}
obstacles:
  - {id: O1, vertices: [[1.1, 2.7], [1.9, 2.7], [1.9, 3.2], [1.1, 3.2]]}
  - {id: O2, vertices: [[2.6, 1.3], [3.4, 1.3], [3.4, 1.8], [2.6, 1.8]]}
controller:
  weights: {Q: 1.0, R: [0.1, 0.1], P: auto, rate: [0.2, 0.2]}
