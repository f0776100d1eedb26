"""Matplotlib figures written to files (object API: no pyplot, no global backend state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from monoexplore.world.floorplan import rasterize_room
from monoexplore.world.room import Room


def draw_floorplan(ax: Axes, room: Room, resolution_m: float = 0.05) -> None:
    """True floor plan: free space white, walls/obstacles in the flight slice grey, textured
    surfaces dark, plain (featureless) surfaces light blue."""
    plan = rasterize_room(room, resolution_m)
    h, w = plan.occupied.shape
    ox, oy = plan.origin_xy
    rgb = np.ones((h, w, 3))
    rgb[plan.occupied] = (0.78, 0.78, 0.78)
    rgb[plan.surface & ~plan.textured_surface] = (0.55, 0.75, 0.95)
    rgb[plan.textured_surface] = (0.25, 0.25, 0.25)
    extent = (ox, ox + w * resolution_m, oy, oy + h * resolution_m)
    ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (world)")
    ax.set_ylabel("y [m] (world)")


def plot_trajectory(
    room: Room, xyz: np.ndarray, yaw: np.ndarray | None, out_png: str | Path, title: str
) -> None:
    """The flown path over the true floor plan, with viewing directions."""
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot()
    draw_floorplan(ax, room)
    ax.plot(xyz[:, 0], xyz[:, 1], "-", color="tab:red", lw=1.5, label="flown path (truth)")
    ax.plot(*room.start.position, "o", color="tab:green", label="take-off")
    if yaw is not None and len(yaw):
        k = slice(0, None, max(1, len(yaw) // 40))
        ax.quiver(xyz[k, 0], xyz[k, 1], np.cos(yaw[k]), np.sin(yaw[k]), color="tab:orange",
                  scale=25, width=0.004, label="camera direction")  # fmt: skip
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


def save_mosaic(images: list[np.ndarray], out_png: str | Path, cols: int = 2) -> None:
    """Tile RGB frames into one PNG."""
    import cv2

    rows = -(-len(images) // cols)
    h, w = images[0].shape[:2]
    canvas = np.zeros((rows * h, cols * w, 3), dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, cols)
        canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = img
    cv2.imwrite(str(out_png), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR))
