"""Scale adaptation (thesis §5.2.4): move map content when the SLAM scale changes.

A new scale ``factor`` (new metric size / old) holds the published ``fixed`` point still:
``p' = fixed + factor * (p - fixed)``. Grids are resampled by nearest cell so that every old
cell lands in the cell containing its mapped centre and the new region has no holes.
"""

from __future__ import annotations

import math

import numpy as np

from monoexplore.errors import ConfigError
from monoexplore.explore.grid import GridGeometry


def check_rescale(fixed: tuple[float, ...], factor: float) -> tuple[float, float, float]:
    """Validate a rescale event; returns the fixed point as (x, y, z) (z = 0 if absent)."""
    if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
        raise ConfigError(f"rescale factor must be a positive finite number, got {factor!r}")
    pt = tuple(float(v) for v in fixed)
    if len(pt) not in (2, 3) or not all(math.isfinite(v) for v in pt):
        raise ConfigError(f"rescale fixed point must be finite (x, y[, z]), got {fixed!r}")
    return (pt[0], pt[1], pt[2] if len(pt) == 3 else 0.0)


def rescale_points(points: np.ndarray, fixed: tuple[float, ...], factor: float) -> np.ndarray:
    """``p' = fixed + factor (p - fixed)`` for (N, 2) or (N, 3) points."""
    pts = np.asarray(points, dtype=float)
    f = np.asarray(fixed[: pts.shape[1]], dtype=float)
    return f + factor * (pts - f)


def _gather(layer: np.ndarray, geo: GridGeometry, fixed_xy: np.ndarray, factor: float):
    """Inverse map: each new cell takes the old cell under its pre-image (for factor >= 1)."""
    xs, ys = geo.centres()
    src = fixed_xy + (np.stack([xs, ys], axis=-1) - fixed_xy) / factor
    rc = geo.cells_of(src.reshape(-1, 2))
    ok = geo.inside(rc[:, 0], rc[:, 1])
    out = np.zeros(layer.size, dtype=layer.dtype)
    out[ok] = layer[rc[ok, 0], rc[ok, 1]]
    return out.reshape(layer.shape)


def _scatter(layer: np.ndarray, geo: GridGeometry, fixed_xy: np.ndarray, factor: float):
    """Forward map: each set old cell marks the new cell containing its mapped centre."""
    rows, cols = np.nonzero(layer)
    centres = np.stack(geo.centre_of(rows, cols), axis=-1)
    rc = geo.cells_of(fixed_xy + factor * (centres - fixed_xy))
    ok = geo.inside(rc[:, 0], rc[:, 1])
    out = np.zeros_like(layer)
    out[rc[ok, 0], rc[ok, 1]] = layer[rows[ok], cols[ok]]
    return out


def rescale_layer(
    layer: np.ndarray, geo: GridGeometry, fixed_xy: tuple[float, float], factor: float
) -> np.ndarray:
    """Resample a grid layer (bool or counts) about ``fixed_xy``; content leaving the grid drops.

    Growing (factor >= 1) gathers, so the enlarged region has no holes; shrinking scatters, so
    no set cell is lost. Either way every old cell lands in the cell containing
    ``fixed + factor (centre - fixed)``.
    """
    fxy = np.asarray(fixed_xy[:2], dtype=float)
    if factor >= 1.0:
        return _gather(layer, geo, fxy, factor)
    return _scatter(layer, geo, fxy, factor)
