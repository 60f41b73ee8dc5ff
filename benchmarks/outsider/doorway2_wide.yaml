name: outsider-doorway2-wide
description: >-
  Written from the docs only by someone who had not seen the built-in scenes. Two rooms joined by a
  1.2 m door in a 0.3 m wall (the robots are 0.4 m x 0.3 m); two robots swap rooms through it. The door is
  widened to 2.2 m, following check's note on outsider-doorway2 ("a gap between two obstacles needs >= 2.019 m").
dt: 0.2
horizon: 20
steps: 200
seed: 0
workspace: [0.0, 10.0, 0.0, 6.0]
disturbance: {position: 0.005, heading: 0.002}
robot:
  offset: 0.2
  footprint: {box: {length: 0.4, width: 0.3, center: [-0.15, 0.0]}}
  v_max: 1.0
  omega_max: 1.5
agents:
  - {id: a1, start: [1.5, 2.0, 0.0], goal: [8.5, 4.0]}
  - {id: a2, start: [8.5, 2.0, 3.1416], goal: [1.5, 4.0]}
obstacles:
  - {id: wall_low, vertices: [[4.85, 0.0], [5.15, 0.0], [5.15, 1.9], [4.85, 1.9]]}
  - {id: wall_high, vertices: [[4.85, 4.1], [5.15, 4.1], [5.15, 6.0], [4.85, 6.0]]}
