name: outsider-lcorridor-moved
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. An L-shaped corridor
  2 m wide (one leg along the bottom, one up the right side of a 9 m x 9 m box; the inside of the L is
  one rectangular block) with two robots entering from its two ends, so they meet inside. The starts are
  moved 0.01 m away from the block, following check's advice on outsider-lcorridor (condition 5h: "move
  the start by 0.009345 m"); the goals are unchanged.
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
  - {id: east, start: [0.8, 0.99, 0.0], goal: [8.0, 8.2]}
  - {id: south, start: [8.01, 8.2, -1.5708], goal: [0.8, 1.0]}
obstacles:
  - {id: inner, vertices: [[0.0, 2.0], [7.0, 2.0], [7.0, 9.0], [0.0, 9.0]]}
