"""Obstacles for the path trackers: the `obstacles` parameter (polygons, occupancy grids), a costmap
with its distance field, and the truck's footprint checked against it, coarse to fine.

Not specific to a tracking law: PathMPPI's critics use them (controllers/mppi/critics.py), and any
tracker that avoids obstacles would. Arrays are float32 (FLOAT), the precision of MPPI's rollouts
whose poses are looked up here by the thousand (controllers/mppi/__init__.py, "Units").
"""

from __future__ import annotations

import json
import math
from pathlib import Path as FilePath
from typing import Any, NamedTuple, Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from forklift_cosim.plant.params import ParameterError, PlantParams

FLOAT = np.float32
OBSTACLES_ALLOWED = ("'' (none), JSON polygons [[[x, y], ...], ...] (m), or a .json file holding "
                     "{\"polygons\": [...]} and/or {\"grid\": {\"resolution\": m, \"origin\": [x, y], "
                     "\"occupied\": [[0/1, ...], ...]}}")


class OccupancyGrid(NamedTuple):
    """Occupied cells: occupied[j, i] covers x in origin_x + [i, i+1)*resolution, y likewise with j."""

    occupied: np.ndarray  # bool (ny, nx)
    origin: tuple[float, float]  # m, corner of cell [0, 0]
    resolution: float  # m


def parse_obstacles(spec: str) -> tuple[list[np.ndarray], list[OccupancyGrid]]:
    """Polygons ((n, 2) arrays, n >= 3, m) and occupancy grids from the `obstacles` parameter.

    '' means none. A string starting with '[' is a JSON list of polygons. Otherwise it names a .json
    file with "polygons" (same list) and/or "grid": {"resolution": r, "origin": [x0, y0],
    "occupied": rows}, row j holding the cells at y0 + j*r (the first row is the lowest y), non-zero
    meaning occupied."""
    text = spec.strip()
    if not text:
        return [], []
    try:
        if text.startswith("["):
            data = {"polygons": json.loads(text)}
        else:
            file = FilePath(text)
            if file.suffix.lower() != ".json" or not file.is_file():
                raise ValueError("not a readable .json file")
            data = json.loads(file.read_text())
            if not isinstance(data, dict) or not ({"polygons", "grid"} & set(data)):
                raise ValueError("the file has neither 'polygons' nor 'grid'")
        polygons = []
        for polygon in data.get("polygons", []):
            points = np.asarray(polygon, dtype=float)
            if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3 or not np.all(np.isfinite(points)):
                raise ValueError(f"polygon {polygon!r:.60} is not a list of >= 3 finite [x, y]")
            polygons.append(points)
        grids = []
        if "grid" in data:
            grid = data["grid"]
            occupied = np.asarray(grid["occupied"], dtype=float) != 0.0
            resolution = float(grid["resolution"])
            origin = (float(grid["origin"][0]), float(grid["origin"][1]))
            if occupied.ndim != 2 or occupied.size == 0 or not resolution > 0.0:
                raise ValueError("grid needs a 2-D 'occupied' and a 'resolution' > 0")
            grids.append(OccupancyGrid(occupied, origin, resolution))
    except (OSError, ValueError, KeyError, IndexError, TypeError) as error:
        raise ParameterError("obstacles", _short(spec), f"{OBSTACLES_ALLOWED} ({error})") from error
    return polygons, grids


def _points_in_polygon(px: np.ndarray, py: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which points (px, py) lie inside the polygon."""
    inside = np.zeros(px.shape, dtype=bool)
    for (x1, y1), (x2, y2) in zip(polygon, np.roll(polygon, -1, axis=0)):
        crosses = (y1 > py) != (y2 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (px < x_cross)
    return inside


class Costmap:
    """Occupied cells and their distance field on a regular grid covering the path and the obstacles.

    A cell is occupied when its centre lies in a polygon or a polygon's edge crosses it, so the
    polygons lie within the occupied cells. clearance(x, y): the distance [m] between the centres of
    the point's cell and of the nearest occupied cell, less a cell diagonal: a lower bound of the
    point's distance to the obstacles, 0 in and next to an occupied cell, FAR off the map (the map
    reaches well beyond the path and the obstacles; nothing is known out there)."""

    FAR = 1.0e3  # m, clearance off the map

    def __init__(self, polygons: Sequence[np.ndarray], grids: Sequence[OccupancyGrid],
                 bounds: tuple[float, float, float, float], resolution: float):
        x_min, y_min, x_max, y_max = bounds
        for polygon in polygons:
            x_min, y_min = min(x_min, polygon[:, 0].min()), min(y_min, polygon[:, 1].min())
            x_max, y_max = max(x_max, polygon[:, 0].max()), max(y_max, polygon[:, 1].max())
        for grid in grids:
            ny, nx = grid.occupied.shape
            x_min, y_min = min(x_min, grid.origin[0]), min(y_min, grid.origin[1])
            x_max = max(x_max, grid.origin[0] + nx * grid.resolution)
            y_max = max(y_max, grid.origin[1] + ny * grid.resolution)
        self.resolution = resolution
        self.origin = (x_min, y_min)
        nx = int(math.ceil((x_max - x_min) / resolution)) + 1
        ny = int(math.ceil((y_max - y_min) / resolution)) + 1
        occupied = np.zeros((ny, nx), dtype=bool)
        for polygon in polygons:
            self._rasterise_polygon(occupied, polygon)
        centres_x = x_min + (np.arange(nx) + 0.5) * resolution
        centres_y = y_min + (np.arange(ny) + 0.5) * resolution
        for grid in grids:
            gi = np.floor((centres_x - grid.origin[0]) / grid.resolution).astype(int)
            gj = np.floor((centres_y - grid.origin[1]) / grid.resolution).astype(int)
            ok_i = (gi >= 0) & (gi < grid.occupied.shape[1])
            ok_j = (gj >= 0) & (gj < grid.occupied.shape[0])
            block = grid.occupied[np.ix_(gj[ok_j], gi[ok_i])]
            occupied[np.ix_(ok_j, ok_i)] |= block
        self.occupied = occupied
        distance = (distance_transform_edt(~occupied) * resolution if occupied.any()
                    else np.full(occupied.shape, self.FAR))
        clearance = np.maximum(distance - math.sqrt(2.0) * resolution, 0.0)
        # A border of FAR cells: indices clipped into it read "free, far" for any point off the map.
        self._clearance = np.pad(clearance, 1, constant_values=self.FAR).astype(FLOAT)
        self._flat = self._clearance.ravel()
        self._nx = nx + 2
        self._shape = (ny, nx)

    def _rasterise_polygon(self, occupied: np.ndarray, polygon: np.ndarray) -> None:
        res = self.resolution
        x0, y0 = self.origin
        i0 = max(int((polygon[:, 0].min() - x0) / res) - 1, 0)
        j0 = max(int((polygon[:, 1].min() - y0) / res) - 1, 0)
        i1 = min(int((polygon[:, 0].max() - x0) / res) + 2, occupied.shape[1])
        j1 = min(int((polygon[:, 1].max() - y0) / res) + 2, occupied.shape[0])
        cx, cy = np.meshgrid(x0 + (np.arange(i0, i1) + 0.5) * res, y0 + (np.arange(j0, j1) + 0.5) * res)
        occupied[j0:j1, i0:i1] |= _points_in_polygon(cx, cy, polygon)
        # The edges too, so a polygon thinner than a cell still blocks.
        for start, end in zip(polygon, np.roll(polygon, -1, axis=0)):
            count = max(2, int(math.ceil(np.hypot(*(end - start)) / (0.5 * res))) + 1)
            t = np.linspace(0.0, 1.0, count)[:, None]
            points = start + t * (end - start)
            i = np.floor((points[:, 0] - x0) / res).astype(int)
            j = np.floor((points[:, 1] - y0) / res).astype(int)
            occupied[j, i] = True

    def clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Clearance [m] at the points (any shape, float32)."""
        inv = FLOAT(1.0 / self.resolution)
        # Column and row in the bordered grid, clipped into the border (truncation = floor once >= 0).
        i = (x - FLOAT(self.origin[0] - self.resolution)) * inv
        np.clip(i, 0.0, FLOAT(self._nx - 1), out=i)
        j = (y - FLOAT(self.origin[1] - self.resolution)) * inv
        np.clip(j, 0.0, FLOAT(self._shape[0] + 1), out=j)
        flat = j.astype(np.intp)
        flat *= self._nx
        flat += i.astype(np.intp)
        return self._flat.take(flat)


class Footprint:
    """The truck's outline in its own frame (x forward along the heading, y left), from the fork tips
    to the counterweight, and the views of it that the collision check uses:

    - the circumscribed circle about the rectangle's centre;
    - circles of equal radius centred on the long axis that together cover the rectangle, each
      covering one slice of it;
    - outline samples every `spacing` m (corners included), grouped by the slice they lie in."""

    def __init__(self, front: float, rear: float, half_width: float, spacing: float):
        self.front, self.rear, self.half_width, self.spacing = front, rear, half_width, spacing
        length = front + rear
        self.centre_offset = FLOAT(0.5 * (front - rear))
        self.circumscribed_radius = math.hypot(0.5 * length, half_width)
        count = max(1, math.ceil(length / half_width))
        pitch = length / count
        self.circle_offsets = (-rear + pitch * (np.arange(count) + 0.5)).astype(FLOAT)
        self.circle_radius = float(math.hypot(0.5 * pitch, half_width))
        sides = []
        for start, end in zip(self._corners_local(), np.roll(self._corners_local(), -1, axis=0)):
            samples = max(1, math.ceil(np.hypot(*(end - start)) / spacing))
            sides.append(start + (np.arange(samples)[:, None] / samples) * (end - start))
        outline = np.concatenate(sides).astype(FLOAT)
        owner = np.clip(np.floor((outline[:, 0] + rear) / pitch).astype(int), 0, count - 1)
        self.outline_slices = [(outline[owner == k, 0], outline[owner == k, 1]) for k in range(count)]

    @classmethod
    def of_truck(cls, plant: PlantParams, wheelbase: float, body_width: float, body_rear_overhang: float,
                 spacing: float) -> Footprint:
        """Forks: fork tip at -fork_heel_x + fork_length ahead of the front axle; body to
        wheelbase + body_rear_overhang behind it, body_width wide; outline samples every spacing [m]."""
        return cls(-plant.fork_heel_x + plant.fork_length, wheelbase + body_rear_overhang, 0.5 * body_width, spacing)

    def _corners_local(self) -> np.ndarray:
        front, rear, half = self.front, self.rear, self.half_width
        return np.array([[front, half], [-rear, half], [-rear, -half], [front, -half]])

    def corners(self, x: float, y: float, yaw: float) -> np.ndarray:
        """(4, 2) world corners at a pose."""
        c, s = math.cos(yaw), math.sin(yaw)
        local = self._corners_local()
        return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])

    def check(self, costmap: Costmap, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
              reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(clearance, near, lethal) for poses (any shape), coarse to fine:

        1. the circumscribed circle: poses farther than `reach` from every obstacle are done;
        2. the circle cover: each circle's clearance bounds its slice's from below;
        3. the outline samples of the slices whose circle comes within spacing/2 of an obstacle:
           the slice's clearance is then their least clearance less spacing/2 (every outline point
           is that close to a sample). clearance: the least over the slices, a lower bound of the
           footprint's. lethal: clearance < 0, or a circle centre in (or next to) an occupied cell,
           so a pose passed as free is free. near: clearance < spacing/2."""
        cos, sin = np.cos(yaw).ravel(), np.sin(yaw).ravel()
        x, y, shape = x.ravel(), y.ravel(), x.shape
        clearance = costmap.clearance(x + self.centre_offset * cos, y + self.centre_offset * sin)
        clearance -= FLOAT(self.circumscribed_radius)
        lethal = np.zeros(clearance.shape, dtype=bool)
        close = np.flatnonzero(clearance < FLOAT(reach))
        if close.size:
            cx, cy, cc, cs = x[close], y[close], cos[close], sin[close]
            band = FLOAT(0.5 * self.spacing)
            slices = np.stack([costmap.clearance(cx + offset * cc, cy + offset * cs)
                               for offset in self.circle_offsets])
            hit = (slices <= 0.0).any(axis=0)
            slices -= FLOAT(self.circle_radius)
            for (px, py), slice_clearance in zip(self.outline_slices, slices):
                flagged = np.flatnonzero((slice_clearance < band) & ~hit)
                if flagged.size:
                    fx, fy, fc, fs = cx[flagged, None], cy[flagged, None], cc[flagged, None], cs[flagged, None]
                    points = costmap.clearance(fx + fc * px - fs * py, fy + fs * px + fc * py)
                    slice_clearance[flagged] = points.min(axis=1) - band
            clearance[close] = slices.min(axis=0)
            lethal[close] = hit | (clearance[close] < 0.0)
        near = clearance < FLOAT(0.5 * self.spacing)
        return clearance.reshape(shape), near.reshape(shape), lethal.reshape(shape)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
