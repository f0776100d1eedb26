"""The world as it truly is: room files, procedural textures, true floor plans.

Ground truth lives here. The autonomy stack (slam, fusion, control, explore) must never import
this package; import-linter enforces it.
"""

from monoexplore.world.generator import (
    GeneratedRoom,
    RoomGenConfig,
    generate_room,
    generate_room_dict,
    generate_room_yaml,
)
from monoexplore.world.loader import (
    HULL_RADIUS_M,
    builtin_rooms,
    load_room,
    room_from_dict,
    room_from_yaml,
    room_to_dict,
)
from monoexplore.world.room import (
    BoxObstacle,
    CylinderObstacle,
    Lighting,
    Obstacle,
    Room,
    StartPose,
    Texture,
    WallOverride,
)
from monoexplore.world.roomspec import expand_room_specs
from monoexplore.world.textures import generate_texture, surface_seed

__all__ = [
    "HULL_RADIUS_M",
    "BoxObstacle",
    "CylinderObstacle",
    "GeneratedRoom",
    "Lighting",
    "Obstacle",
    "Room",
    "RoomGenConfig",
    "StartPose",
    "Texture",
    "WallOverride",
    "builtin_rooms",
    "expand_room_specs",
    "generate_room",
    "generate_room_dict",
    "generate_room_yaml",
    "generate_texture",
    "load_room",
    "room_from_dict",
    "room_from_yaml",
    "room_to_dict",
    "surface_seed",
]
