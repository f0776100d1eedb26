# corridor — the dead end of thesis Fig. 5.11: a 4 m x 4 m hall whose east wall opens into a
# corridor 2.4 m wide and 6 m long that ends in a closed (postered) wall. Once the drone has
# flown down the corridor every cell ahead is too close to the end wall and every cell behind
# is visited, so the planner must fall back to the fixed circle strategy (thesis §5.3.1).
# Textured walls (brick, poster, concrete), concrete floor, one bookshelf in the hall.
# Start in the hall facing east, down the corridor.
version: 1
name: corridor
ceiling: 2.7
outline: [[0, 0], [4, 0], [4, 0.8], [10, 0.8], [10, 3.2], [4, 3.2], [4, 4], [0, 4]]
wall_texture: brick
walls:
  - {edge: 0, texture: poster}     # hall south
  - {edge: 3, texture: poster}     # the dead end
  - {edge: 4, texture: concrete}   # corridor north
  - {edge: 6, texture: poster}     # hall north
  - {edge: 7, texture: concrete}   # hall west
floor_texture: concrete
ceiling_texture: plain
obstacles:
  - {type: box, center: [0.3, 3.5], size: [0.6, 1.0], height: 1.9, texture: bookshelf}
start: {position: [1.8, 2.0], yaw: 0.0}
lighting: {ambient: 0.5, directional: 0.5}
