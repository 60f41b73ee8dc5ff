name: outsider-circle6
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. 6 robots on a circle
  of radius 3.0 m swap to the antipodal points (no obstacles).
dt: 0.2
horizon: 20
steps: 150
seed: 0
workspace: [-4.5, 4.5, -4.5, 4.5]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: c0, start: [2.985, 0.300, -3.0416], goal: [-2.985, -0.300]}
  - {id: c1, start: [1.233, 2.735, -1.9944], goal: [-1.233, -2.735]}
  - {id: c2, start: [-1.752, 2.435, -0.9472], goal: [1.752, -2.435]}
  - {id: c3, start: [-2.985, -0.300, 0.1000], goal: [2.985, 0.300]}
  - {id: c4, start: [-1.233, -2.735, 1.1472], goal: [1.233, 2.735]}
  - {id: c5, start: [1.752, -2.435, 2.1944], goal: [-1.752, 2.435]}
