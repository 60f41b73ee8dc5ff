name: outsider-lcorridor-wide
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. An L-shaped corridor
  4.0 m wide (one leg along the bottom, one up the right side of a 9 m x 9 m box; the inside of the L is
  one rectangular block) with two robots entering from its two ends, so they meet inside. Widened from
  outsider-lcorridor's 2 m so that two hold points can pass side by side: the strip they may use is 1.009 m
  (R_obs) from the block and 0.399 m (r_p(N) + beta) from the wall, 2.59 m wide at 4.0 m, D_ij = 2.418 m.
dt: 0.2
horizon: 20
steps: 200
seed: 0
workspace: [0.0, 9.0, 0.0, 9.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: east, start: [0.8, 2.0, 0.0], goal: [7.0, 8.2]}
  - {id: south, start: [7.0, 8.2, -1.5708], goal: [0.8, 2.0]}
obstacles:
  - {id: inner, vertices: [[0.0, 4.0], [5.0, 4.0], [5.0, 9.0], [0.0, 9.0]]}
