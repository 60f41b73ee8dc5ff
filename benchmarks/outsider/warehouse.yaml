name: outsider-warehouse
description: >-
  Written from the docs only (README "Scenario files", drmpc check, docs/formulation.md) by someone who
  had not seen the built-in scenes. A 22 m x 14 m warehouse with eight shelves of different sizes in three
  staggered rows and seven robots crossing it, goals 12-17 m from the starts (beyond one horizon's reach).
dt: 0.2
horizon: 20
steps: 300
seed: 0
workspace: [0.0, 22.0, 0.0, 14.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: r1, start: [1.0, 1.0, 0.0], goal: [15.0, 4.5]}
  - {id: r2, start: [21.0, 1.0, 3.1416], goal: [7.0, 4.5]}
  - {id: r3, start: [1.0, 8.0, 0.0], goal: [16.0, 8.0]}
  - {id: r4, start: [21.0, 8.0, 3.1416], goal: [9.0, 12.5]}
  - {id: r5, start: [1.0, 13.0, 0.0], goal: [12.0, 7.5]}
  - {id: r6, start: [21.0, 13.0, 3.1416], goal: [4.0, 11.0]}
  - {id: r7, start: [12.0, 13.0, -1.5708], goal: [9.0, 1.0]}
obstacles:
  - {id: S1, vertices: [[3.0, 2.5], [8.0, 2.5], [8.0, 3.5], [3.0, 3.5]]}
  - {id: S2, vertices: [[10.0, 2.5], [17.0, 2.5], [17.0, 3.2], [10.0, 3.2]]}
  - {id: S3, vertices: [[3.0, 5.5], [6.0, 5.5], [6.0, 6.7], [3.0, 6.7]]}
  - {id: S4, vertices: [[8.5, 5.5], [15.0, 5.5], [15.0, 6.3], [8.5, 6.3]]}
  - {id: S5, vertices: [[17.0, 5.5], [20.0, 5.5], [20.0, 7.0], [17.0, 7.0]]}
  - {id: S6, vertices: [[4.0, 9.0], [11.0, 9.0], [11.0, 9.8], [4.0, 9.8]]}
  - {id: S7, vertices: [[13.0, 9.0], [19.0, 9.0], [19.0, 10.2], [13.0, 10.2]]}
  - {id: S8, vertices: [[1.5, 10.8], [2.5, 10.8], [2.5, 12.0], [1.5, 12.0]]}
