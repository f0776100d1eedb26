# office — a furnished 7 m x 5.5 m rectangular office: two desks along the south wall, a
# meeting table, a fabric sofa, a tall bookshelf against the east wall and a cabinet in the
# north-west corner. Walls mostly textured (posters south and north, brick east); only the
# west wall is plain. Carpet floor. Start in the middle, facing east (the bookshelf).
version: 1
name: office
ceiling: 2.7
outline: [[0, 0], [7, 0], [7, 5.5], [0, 5.5]]
wall_texture: plain
walls:
  - {edge: 0, texture: poster}   # south
  - {edge: 1, texture: brick}    # east
  - {edge: 2, texture: poster}   # north
floor_texture: carpet
ceiling_texture: plain
obstacles:
  - {type: box, center: [1.3, 0.4], size: [1.6, 0.8], height: 0.75, texture: wood}        # desk
  - {type: box, center: [4.0, 0.4], size: [1.6, 0.8], height: 0.75, texture: wood}        # desk
  - {type: box, center: [3.5, 4.2], size: [1.8, 0.9], height: 0.75, texture: wood}        # table
  - {type: box, center: [5.6, 5.1], size: [1.4, 0.8], height: 0.8, texture: fabric}       # sofa
  - {type: box, center: [6.8, 2.75], size: [0.4, 2.0], height: 2.0, texture: bookshelf}
  - {type: box, center: [0.25, 4.3], size: [0.5, 1.0], height: 1.8, texture: wood}        # cabinet
start: {position: [3.5, 2.4], yaw: 0.0}
lighting: {ambient: 0.5, directional: 0.5}
