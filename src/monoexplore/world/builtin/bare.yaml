# bare — the thesis's failure case (§5.5 conclusion: "without features ... the system can not
# detect obstacles"): an unfurnished 6 m x 5 m room with plain walls, a plain floor and a
# plain ceiling; only the north wall carries posters. The drone starts facing a plain wall.
version: 1
name: bare
ceiling: 2.7
outline: [[0, 0], [6, 0], [6, 5], [0, 5]]
wall_texture: plain
walls:
  - {edge: 2, texture: poster}   # north: the only textured surface
floor_texture: plain
ceiling_texture: plain
obstacles: []
start: {position: [3.0, 2.5], yaw: 0.0}
lighting: {ambient: 0.5, directional: 0.5}
