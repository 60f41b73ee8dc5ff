name: outsider-forest
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. A 14 m x 10 m field with six
  convex obstacles of different shapes placed by hand at irregular places (triangles, quadrilaterals, a
  pentagon, a hexagon) and six robots crossing it: three left to right, two right to left, one top to
  bottom.
dt: 0.2
horizon: 20
steps: 250
seed: 0
workspace: [0.0, 14.0, 0.0, 10.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: f1, start: [0.8, 1.5, 0.0], goal: [13.0, 8.5]}
  - {id: f2, start: [0.8, 5.0, 0.0], goal: [13.0, 5.0]}
  - {id: f3, start: [0.8, 8.5, 0.0], goal: [13.0, 1.5]}
  - {id: f4, start: [13.2, 3.2, 3.1416], goal: [0.8, 6.8]}
  - {id: f5, start: [13.2, 6.8, 3.1416], goal: [0.8, 3.2]}
  - {id: f6, start: [7.0, 9.2, -1.5708], goal: [7.0, 0.8]}
obstacles:
  - {id: T1, vertices: [[3.0, 2.0], [4.5, 1.5], [4.0, 3.2]]}
  - {id: Q2, vertices: [[6.0, 5.0], [7.4, 4.6], [7.8, 5.8], [6.4, 6.4]]}
  - {id: P3, vertices: [[9.4, 2.0], [10.4, 1.8], [10.9, 2.6], [10.2, 3.3], [9.3, 3.0]]}
  - {id: Q4, vertices: [[3.2, 6.6], [4.4, 6.2], [4.8, 7.2], [3.6, 7.6]]}
  - {id: T5, vertices: [[8.5, 7.5], [10.0, 7.0], [9.5, 8.8]]}
  - {id: H6, vertices: [[12.1, 5.5], [11.8, 6.02], [11.2, 6.02], [10.9, 5.5], [11.2, 4.98], [11.8, 4.98]]}
