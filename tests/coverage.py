"""Coverage of an area by the union of boats' true tracks: the share of
the area's 1 m cells within half a swath of some track sample. The tracks
are SIM_STATE truths (4 Hz, 0.4 m apart at survey speed, so a disc per
sample leaves no gaps along a track)."""
import math

import numpy as np

EARTH_R = 6_371_000.0


def to_ne(origin, lat, lon):
    """North, east of `origin` (lat, lon degrees), m."""
    return (math.radians(lat - origin[0]) * EARTH_R,
            math.radians(lon - origin[1]) * EARTH_R * math.cos(math.radians(origin[0])))


def _inside(poly, xs, ys):
    """Even-odd rule for many points at once."""
    inside = np.zeros(xs.shape, dtype=bool)
    for (x1, y1), (x2, y2) in zip(poly, poly[1:] + poly[:1]):
        crosses = (y1 > ys) != (y2 > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            at = x1 + (ys - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (xs < at)
    return inside


def coverage(area_lonlat, tracks, half_swath, cell=1.0):
    """Percent of the polygon `area_lonlat` ([(lon, lat), ...], the outer
    ring of a GeoJSON polygon) within `half_swath` m of a point of
    `tracks` ([(lat, lon), ...])."""
    origin = (area_lonlat[0][1], area_lonlat[0][0])
    poly = [to_ne(origin, lat, lon)[::-1] for lon, lat in area_lonlat]  # (east, north)
    xs = [p[0] for p in poly]
    ys = [p[1] for p in poly]
    x0, y0 = min(xs), min(ys)
    nx, ny = int((max(xs) - x0) / cell) + 1, int((max(ys) - y0) / cell) + 1
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * cell, y0 + (np.arange(ny) + 0.5) * cell)
    area = _inside(poly, gx, gy)
    covered = np.zeros_like(area)
    r = int(math.ceil(half_swath / cell))
    dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    disc = (dx * cell) ** 2 + (dy * cell) ** 2 <= half_swath ** 2
    for lat, lon in tracks:
        n, e = to_ne(origin, lat, lon)
        i, j = int((n - y0) / cell), int((e - x0) / cell)
        if i + r < 0 or j + r < 0 or i - r >= ny or j - r >= nx:
            continue
        i0, j0 = max(i - r, 0), max(j - r, 0)
        i1, j1 = min(i + r + 1, ny), min(j + r + 1, nx)
        covered[i0:i1, j0:j1] |= disc[i0 - (i - r):i1 - (i - r), j0 - (j - r):j1 - (j - r)]
    return 100.0 * np.count_nonzero(covered & area) / np.count_nonzero(area)
