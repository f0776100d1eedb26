# AIRlab — the irregular laboratory room of the thesis's first scenario (§5.5, Fig. 5.14),
# reconstructed from its description: a 9 m x 6 m room with a 6.5 m x 1.5 m part protruding
# to the north (the outline is not convex), a full-height concrete pillar near the middle,
# desks (0.75 m, wood) along the walls and as an island, and tall cabinets (1.9-2.0 m).
# Posters on the south, north and west walls; the east wall and the notch are plain (nothing
# for PTAM to see there except the cabinets standing against them). Carpet floor.
# Start: in the west part, facing east (towards the pillar), >= 1 m from everything.
version: 1
name: airlab
ceiling: 2.7
outline: [[0, 0], [9, 0], [9, 6], [6.5, 6], [6.5, 7.5], [0, 7.5]]
wall_texture: plain
walls:
  - {edge: 0, texture: poster}     # south, 9 m
  - {edge: 3, texture: concrete}   # west face of the notch, 1.5 m
  - {edge: 4, texture: poster}     # north wall of the protruding part, 6.5 m
  - {edge: 5, texture: poster}     # west, 7.5 m
floor_texture: carpet
ceiling_texture: plain
obstacles:
  - {type: cylinder, center: [4.5, 3.6], radius: 0.3, height: 2.7, texture: concrete}  # pillar
  - {type: box, center: [2.2, 0.4], size: [1.6, 0.8], height: 0.75, texture: wood}     # desk S
  - {type: box, center: [5.8, 0.4], size: [1.6, 0.8], height: 0.75, texture: wood}     # desk S
  - {type: box, center: [0.4, 5.0], size: [0.8, 1.6], height: 0.75, texture: wood}     # desk W
  - {type: box, center: [7.0, 3.4], size: [1.6, 1.2], height: 0.75, texture: wood}     # island
  - {type: box, center: [5.6, 7.1], size: [1.2, 0.8], height: 0.75, texture: wood}     # desk N
  - {type: box, center: [8.75, 1.5], size: [0.5, 1.2], height: 1.9, texture: bookshelf}
  - {type: box, center: [8.75, 4.8], size: [0.5, 1.0], height: 2.0, texture: wood}     # cabinet
  - {type: box, center: [3.0, 7.25], size: [1.4, 0.5], height: 1.9, texture: bookshelf}
start: {position: [2.0, 3.0], yaw: 0.0}
lighting: {ambient: 0.45, directional: 0.6}
