name: outsider-mixed
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. Four different robots
  cross a 10 m x 10 m hall past a pillar (an octagon of radius 0.6 m) in the middle: a small fast one,
  a large slow-turning base, a long pentagonal body, and a slow robot (0.3 m/s).
dt: 0.2
horizon: 20
steps: 250
seed: 0
workspace: [0.0, 10.0, 0.0, 10.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - id: small
    start: [1.0, 4.4, 0.0]
    goal: [9.0, 4.4]
    offset: 0.1
    footprint: {box: {length: 0.3, width: 0.25, center: [-0.1, 0.0]}}
    v_max: 1.2
    omega_max: 2.0
  - id: big
    start: [5.6, 1.0, 1.5708]
    goal: [5.6, 9.0]
    offset: 0.3
    footprint: {box: {length: 0.8, width: 0.55, center: [-0.3, 0.0]}}
    v_max: 0.8
    omega_max: 1.0
  - id: long
    start: [9.0, 5.6, 3.1416]
    goal: [1.0, 5.6]
    offset: 0.25
    footprint: {polygon: [[-0.7, -0.2], [0.05, -0.2], [0.15, 0.0], [0.05, 0.2], [-0.7, 0.2]]}
    v_max: 1.0
    omega_max: 1.2
  - id: slow
    start: [4.4, 9.0, -1.5708]
    goal: [4.4, 1.0]
    v_max: 0.3
    omega_max: 0.6
obstacles:
  - id: pillar
    vertices: [[5.6, 5.0], [5.424, 5.424], [5.0, 5.6], [4.576, 5.424], [4.4, 5.0], [4.576, 4.576], [5.0, 4.4], [5.424, 4.576]]
