name: paper
description: >-
  Four robots whose routes cross, two rectangular obstacles between them (our reconstruction of the set-up
  of Dai et al. 2022, dt = 0.6 s, N = 12; the paper's positions, sizes and bounds were lost in extraction,
  so these numbers are ours). Predicted with the exact unicycle and kept d_min apart between samples too;
  paper-euler is the paper-faithful variant (Euler model, sampled instants only). The robots' accelerations
  are limited (a_max, alpha_max) and input changes are weighted in the cost (weights.rate), so the drives
  can follow the inputs.
dt: 0.6
horizon: 12
steps: 40
seed: 0
workspace: [-1.0, 5.5, -1.0, 5.5]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
  a_max: 1.5        # m/s^2: |v(k) - v(k-1)| <= 0.9 m/s per step (robots start at rest)
  alpha_max: 1.0    # rad/s^2: |omega(k) - omega(k-1)| <= 0.6 rad/s per step (condition 8 needs >= 0.91)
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
  d_min: 0.05
  weights: {Q: 1.0, R: [0.1, 0.1], P: auto, rate: [0.2, 0.2]}
  compatibility: auto
  terminal: auto
