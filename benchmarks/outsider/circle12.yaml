name: outsider-circle12
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. 12 robots on a circle
  of radius 5.5 m swap to the antipodal points (no obstacles).
dt: 0.2
horizon: 20
steps: 300
seed: 0
workspace: [-7.0, 7.0, -7.0, 7.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: c0, start: [5.473, 0.549, -3.0416], goal: [-5.473, -0.549]}
  - {id: c1, start: [4.465, 3.212, -2.5180], goal: [-4.465, -3.212]}
  - {id: c2, start: [2.261, 5.014, -1.9944], goal: [-2.261, -5.014]}
  - {id: c3, start: [-0.549, 5.473, -1.4708], goal: [0.549, -5.473]}
  - {id: c4, start: [-3.212, 4.465, -0.9472], goal: [3.212, -4.465]}
  - {id: c5, start: [-5.014, 2.261, -0.4236], goal: [5.014, -2.261]}
  - {id: c6, start: [-5.473, -0.549, 0.1000], goal: [5.473, 0.549]}
  - {id: c7, start: [-4.465, -3.212, 0.6236], goal: [4.465, 3.212]}
  - {id: c8, start: [-2.261, -5.014, 1.1472], goal: [2.261, 5.014]}
  - {id: c9, start: [0.549, -5.473, 1.6708], goal: [-0.549, 5.473]}
  - {id: c10, start: [3.212, -4.465, 2.1944], goal: [-3.212, 4.465]}
  - {id: c11, start: [5.014, -2.261, 2.7180], goal: [-5.014, 2.261]}
