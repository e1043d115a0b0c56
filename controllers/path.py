"""Reference paths for the path trackers: splined waypoints, arc-length samples, speed profile, projection.

Sign conventions (shared with plant/linearise.py and controllers/path_lqr.py):

- A path is the route of the centre of the truck's FRONT axle (the pose point, DESIGN.md).
- ``heading`` is the truck BODY heading expected at each sample, counter-clockwise positive and
  unwrapped (continuous). On a segment driven in reverse (``direction`` = -1) the body heading is
  the travel tangent + pi, so a truck reversing along the path has a small heading error.
- ``curvature`` = d(heading)/ds, with s increasing along the path (in the direction of travel),
  so a left-hand (CCW) turn has kappa > 0 in either direction of travel.
- ``speed`` is signed: negative on reverse segments, 0 at the end and at cusps.
- A projection's ``e_y`` is the signed lateral offset of the query point, positive to the LEFT
  of the path heading (on reverse segments: to the right of the travel direction). The article
  (§9.1) writes "left negative", but its error matrix A = [[0, v], [0, 0]] needs left-positive e_y.

Waypoints are split at cusps (changes of direction) and each direction segment is splined
separately, so a cusp stays sharp. The cusp sample appears twice in the arrays, as the last
sample of one segment and the first of the next (same s, same x, y): a projection stays in its
segment until the caller moves it on (``Path.next_segment_start``), so it never jumps past a cusp
before the truck has stopped there.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path as FilePath
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike

from forklift_cosim.plant.params import ParameterError, PlantParams

# SpeedProfileSettings and tip_lateral_accel are also imported from here by the trackers
from .speed_profile import Segment, SpeedProfile, SpeedProfileSettings, tip_lateral_accel  # noqa: F401
from .tracker_settings import nested, setting

BUILTIN_PATHS = ("straight", "s_curve", "aisle_turn_90", "double_lane_change", "figure_eight",
                 "pallet_approach", "reverse_to_pallet")

PATH_ALLOWED = f"a built-in path name ({', '.join(BUILTIN_PATHS)}) or a readable .csv/.json file"


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# Settings the path trackers declare alike (default, unit, description, range): declared once, here.
_SHARED_SETTINGS: dict[str, Callable[[], Any]] = {
    "path": lambda: setting("s_curve", "", "a built-in path name or a .csv/.json waypoint file"),
    "steer_angle_max": lambda: setting(None, "rad", "steer command limit (0 = the default plant's)", min=0.0,
                                       none_is_zero=True),
    "speed_profile": lambda: nested(SpeedProfileSettings),
    "goal_tolerance": lambda: setting(0.05, "m", "distance to the end that counts as arrived", min=0.0),
    "stop_speed": lambda: setting(0.05, "m/s", "|v| below this counts as stopped", min=0.0),
    "stop_time": lambda: setting(0.5, "s", "near a stop, |speed_ref| <= distance_to_stop/stop_time", min=0.0),
}


def shared_setting(name: str) -> Any:
    """The dataclass field of a setting every path tracker that has it declares alike."""
    return _SHARED_SETTINGS[name]()


class Projection(NamedTuple):
    """Where a point projects onto the path. Lengths in m, angles in rad, speed in m/s."""

    index: int  # type: ignore[assignment]  # nearest sample (pass it back as the next hint); shadows tuple.index
    s: float  # arc length of the foot point
    e_y: float  # lateral offset, positive left of the path heading
    heading: float  # path (body) heading at the foot point
    curvature: float  # 1/m
    speed: float  # signed profile speed at the foot point
    direction: int  # +1 forward, -1 reverse
    x_ref: float
    y_ref: float
    distance_to_end: float  # along the path to its end; negative once past the end
    segment: int  # index of the direction segment
    distance_to_stop: float  # to the end of this segment (the next cusp, or the path's end)


class Path(SpeedProfile):
    """A reference path sampled uniformly in arc length per direction segment. Arrays are read-only.

    Attributes: s, x, y, heading, curvature, direction, speed (numpy arrays), length, name,
    pallet ((x, y, heading) of the pallet face the forks enter, or None), settings,
    lateral_accel_limit (the profile's a_lat [m/s^2]: lateral_accel_max, or the tip-over limit of the
    load set by update_load; speed is rebuilt when it changes).
    Build one with Path.from_waypoints or load_path.
    """

    FAR_DISTANCE = 1.0  # m: beyond this the windowed projection double-checks with a segment-wide search
    WINDOW = 100  # samples the windowed search may walk per call

    def __init__(self, s: ArrayLike, x: ArrayLike, y: ArrayLike, heading: ArrayLike, curvature: ArrayLike,
                 direction: ArrayLike, segments: Sequence[Segment], settings: SpeedProfileSettings, name: str,
                 pallet: tuple[float, float, float] | None = None) -> None:
        self.settings = settings
        self.name = name
        self.pallet = pallet
        self.s, self.x, self.y, self.heading, self.curvature = (
            np.asarray(a, dtype=float) for a in (s, x, y, heading, curvature))
        self.direction = np.asarray(direction, dtype=int)
        self.length = float(self.s[-1])
        self._segments = tuple(segments)
        for array in (self.s, self.x, self.y, self.heading, self.curvature, self.direction):
            array.flags.writeable = False
        # Plain-float copies for the per-step code: numpy scalar access costs ~100 ns each.
        self._xs, self._ys = self.x.tolist(), self.y.tolist()
        self._ss, self._hs, self._ks = self.s.tolist(), self.heading.tolist(), self.curvature.tolist()
        self._segment_of = np.concatenate(
            [np.full(seg.last - seg.first + 1, k) for k, seg in enumerate(self._segments)]).tolist()
        self._init_profile()

    # --- construction ----------------------------------------------------------------------------------
    @classmethod
    def from_waypoints(cls, xy: Any, directions: Any = None, name: str = "custom",
                       settings: SpeedProfileSettings = SpeedProfileSettings(),
                       smoothing: float = 0.0, pallet: tuple[float, float, float] | None = None) -> "Path":
        """Spline waypoints into a path.

        xy: (n, 2) waypoints [m], n >= 2, consecutive ones distinct. directions: one per waypoint
        (or per leg), +1 or -1, the direction of travel LEAVING that waypoint (the last entry is
        unused); a change of direction at waypoint k makes k a cusp. Default: all forward.
        smoothing: allowed RMS distance [m] of the spline from the waypoints (0 interpolates; with
        smoothing the two sides of a cusp may miss each other by about that distance).
        """
        settings.validate()
        points = np.asarray(xy, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2 or not np.all(np.isfinite(points)):
            raise ParameterError("waypoints", _short(xy), "an (n, 2) array of finite x, y [m], n >= 2")
        legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
        if np.min(legs) < 1e-6:
            raise ParameterError("waypoints", _short(xy), "consecutive waypoints at distinct positions")
        n = len(points)
        if directions is None:
            leg_dirs = np.ones(n - 1, dtype=int)
        else:
            dirs = np.asarray(directions)
            if dirs.ndim != 1 or len(dirs) not in (n - 1, n) or not np.all(np.isin(dirs, (-1, 1))):
                raise ParameterError("directions", _short(directions), f"{n - 1} or {n} values, each +1 or -1")
            leg_dirs = dirs[: n - 1].astype(int)
        if not (isinstance(smoothing, (int, float)) and math.isfinite(smoothing) and smoothing >= 0.0):
            raise ParameterError("smoothing", smoothing, "a finite value >= 0 m")

        cusps = [k for k in range(1, n - 1) if leg_dirs[k] != leg_dirs[k - 1]]
        bounds = [0, *cusps, n - 1]
        columns: dict[str, list[float]] = {key: [] for key in ("s", "x", "y", "heading", "curvature", "direction")}
        segments = []
        s_start = 0.0
        for first, last in zip(bounds, bounds[1:]):
            direction = int(leg_dirs[first])
            samples = _spline_segment(points[first:last + 1], direction, smoothing, settings.sample_spacing)
            index = len(columns["s"])
            count = len(samples["s"])
            segments.append(Segment(index, index + count - 1, s_start,
                                     samples["s"][-1] / (count - 1), direction))
            columns["s"].extend(s_start + samples["s"])
            for key in ("x", "y", "heading", "curvature"):
                columns[key].extend(samples[key])
            columns["direction"].extend([direction] * count)
            s_start += samples["s"][-1]
        heading = np.unwrap(np.array(columns["heading"]))
        return cls(columns["s"], columns["x"], columns["y"], heading, columns["curvature"],
                   columns["direction"], segments, settings, name, pallet)

    # --- queries -----------------------------------------------------------------------------------------
    @property
    def segment_count(self) -> int:
        return len(self._segments)

    def segment_bounds(self, segment: int) -> tuple[int, int]:
        """(first, last) sample index of a direction segment."""
        seg = self._segments[segment]
        return seg.first, seg.last

    def next_segment_start(self, index: int) -> int | None:
        """First sample of the segment after the one holding `index` (the far side of the cusp), or None."""
        segment = self._segment_of[index] + 1
        return self._segments[segment].first if segment < len(self._segments) else None

    def follow(self, x: float, y: float, v: float, hint: int | None, tolerance: float,
               stop_speed: float) -> tuple["Projection", bool, bool]:
        """What a tracker does with the projection each step: (projection, crossed, arrived).

        Stopped (|v| < stop_speed) within `tolerance` of a cusp, it moves on to the next direction
        segment (`crossed`); `arrived` is stopped within `tolerance` of the end of the last segment."""
        projection = self.project(x, y, hint)
        crossed = (projection.distance_to_stop < tolerance and abs(v) < stop_speed
                   and projection.segment < self.segment_count - 1)
        if crossed:
            projection = self.project(x, y, self.next_segment_start(projection.index))
        arrived = (projection.segment == self.segment_count - 1 and abs(projection.distance_to_end) < tolerance
                   and abs(v) < stop_speed)
        return projection, crossed, arrived

    def progress(self, projection: "Projection") -> float:
        """Arc length done as a fraction of the path, 0..1."""
        return min(max(projection.s / self.length, 0.0), 1.0)

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) at arc length s [m], clamped to the path; at a cusp, the end of the earlier segment."""
        s = min(max(float(s), 0.0), self.length)
        for seg in self._segments:
            if s <= self._ss[seg.last]:
                break
        i, w = self._locate(seg, s)
        return self._lerp(self._xs, i, w), self._lerp(self._ys, i, w), self._lerp(self._hs, i, w)

    def curvature_at(self, s: float, segment: int) -> float:
        """Curvature [1/m] at arc length s [m] within a direction segment (clamped to it)."""
        i, w = self._locate(self._segments[segment], s)
        return self._lerp(self._ks, i, w)

    def speed_command(self, projection: Projection, lookahead: float, stop_time: float) -> float:
        """A tracker's signed speed reference [m/s] at a projection: the profile `lookahead` [m] ahead,
        its magnitude capped by distance_to_stop / stop_time. The last centimetres are a position loop
        on the stop point (a cusp or the end), so a lagging speed loop that stops short creeps on, and
        one that overshoots comes back."""
        sigma = projection.direction
        profile = sigma * self.reference_speed(projection.s, projection.segment, lookahead)  # its magnitude
        return sigma * min(profile, projection.distance_to_stop / stop_time)

    def project(self, x: float, y: float, hint: int | None = None) -> Projection:
        """Project the point (x, y) [m] onto the path.

        With hint (the previous projection's index) the search walks from the hint to the nearest
        local minimum within the hint's direction segment: O(1) per step. It double-checks with a
        segment-wide search when the walk runs out of window or ends far from the path. Without
        hint it searches the first segment (a run starts at the beginning of its path).
        """
        xs, ys = self._xs, self._ys
        if hint is None:
            seg_index = 0
            seg = self._segments[0]
            i = self._nearest_in(seg, x, y)
        else:
            seg_index = self._segment_of[hint]
            seg = self._segments[seg_index]
            i = min(max(hint, seg.first), seg.last)
            best = (xs[i] - x) ** 2 + (ys[i] - y) ** 2
            for _ in range(self.WINDOW):
                if i < seg.last and (d := (xs[i + 1] - x) ** 2 + (ys[i + 1] - y) ** 2) < best:
                    i, best = i + 1, d
                elif i > seg.first and (d := (xs[i - 1] - x) ** 2 + (ys[i - 1] - y) ** 2) < best:
                    i, best = i - 1, d
                else:
                    break
            else:
                best = -1.0  # window exhausted: not a local minimum
            if best < 0.0 or best > self.FAR_DISTANCE**2:
                j = self._nearest_in(seg, x, y)
                if best < 0.0 or (xs[j] - x) ** 2 + (ys[j] - y) ** 2 < best:
                    i = j
        return self._foot(seg_index, seg, i, x, y)

    # --- internals ---------------------------------------------------------------------------------------
    def _nearest_in(self, seg: Segment, x: float, y: float) -> int:
        sl = slice(seg.first, seg.last + 1)
        return seg.first + int(np.argmin((self.x[sl] - x) ** 2 + (self.y[sl] - y) ** 2))

    def _foot(self, seg_index: int, seg: Segment, i: int, x: float, y: float) -> Projection:
        """Refine the nearest sample i to the nearest point on the chord before or after it."""
        xs, ys = self._xs, self._ys
        a = i if i < seg.last else i - 1  # the chord after i, or before it at the segment's end
        dx, dy = xs[a + 1] - xs[a], ys[a + 1] - ys[a]
        w = ((x - xs[a]) * dx + (y - ys[a]) * dy) / (dx * dx + dy * dy)
        w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
        b = a - 1 if a == i else a + 1  # the other chord at sample i
        if seg.first <= b < seg.last:
            bx, by = xs[b + 1] - xs[b], ys[b + 1] - ys[b]
            u = ((x - xs[b]) * bx + (y - ys[b]) * by) / (bx * bx + by * by)
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            if ((xs[b] + u * bx - x) ** 2 + (ys[b] + u * by - y) ** 2
                    < (xs[a] + w * dx - x) ** 2 + (ys[a] + w * dy - y) ** 2):
                a, w, dx, dy = b, u, bx, by
        hs, ss, ks = self._hs, self._ss, self._ks
        heading = hs[a] + w * (hs[a + 1] - hs[a])
        x_ref, y_ref = xs[a] + w * dx, ys[a] + w * dy
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        e_y = (y - y_ref) * cos_h - (x - x_ref) * sin_h
        s = ss[a] + w * (ss[a + 1] - ss[a])
        overshoot = 0.0
        if w == 1.0 and a + 1 == seg.last:  # clamped at the segment's end: measure how far past it
            overshoot = max(seg.direction * ((x - x_ref) * cos_h + (y - y_ref) * sin_h), 0.0)
        distance_to_end = self.length - s - (overshoot if seg_index == len(self._segments) - 1 else 0.0)
        accel, brake = self._accel, self._brake
        speed = seg.direction * min(accel[a] + w * (accel[a + 1] - accel[a]),
                                    brake[a] + w * (brake[a + 1] - brake[a]))
        return Projection(i, s, e_y, heading, ks[a] + w * (ks[a + 1] - ks[a]), speed, seg.direction,
                          x_ref, y_ref, distance_to_end, seg_index, ss[seg.last] - s - overshoot)

def _short(value: Any) -> str:
    text = repr(value if not isinstance(value, np.ndarray) else value.tolist())
    return text if len(text) <= 80 else text[:77] + "..."


def _spline_segment(points: np.ndarray, direction: int, smoothing: float, spacing: float) -> dict:
    """Spline one direction segment (chord-length parameter) and resample it uniformly in arc length."""
    # Imported here: scipy.interpolate takes ~0.7 s to import, and only waypoint paths need it
    # (every FMU and campaign worker process imports this module).
    from scipy.interpolate import splev, splprep

    chords = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    u = chords / chords[-1]
    degree = min(3, len(points) - 1)
    tck, _ = splprep(points.T, u=u, k=degree, s=len(points) * smoothing**2)
    # Arc length on a fine parameter grid, then invert it for uniform samples.
    fine = np.linspace(0.0, 1.0, max(2000, 20 * len(points)))
    dx, dy = splev(fine, tck, der=1)
    speed = np.hypot(dx, dy)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(fine))])
    count = max(2, math.ceil(arc[-1] / spacing)) + 1
    s = np.linspace(0.0, arc[-1], count)
    u_s = np.interp(s, arc, fine)
    x, y = splev(u_s, tck)
    dx, dy = splev(u_s, tck, der=1)
    if degree >= 2:
        ddx, ddy = splev(u_s, tck, der=2)
        curvature = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    else:
        curvature = np.zeros_like(s)
    travel_heading = np.arctan2(dy, dx)
    heading = travel_heading if direction > 0 else travel_heading + math.pi
    if smoothing == 0.0:  # interpolating: pin the ends exactly on the waypoints (cusps coincide)
        x[0], y[0], x[-1], y[-1] = points[0, 0], points[0, 1], points[-1, 0], points[-1, 1]
    return {"s": s, "x": x, "y": y, "heading": heading, "curvature": curvature}


# --- built-in paths ----------------------------------------------------------------------------------------
class _Piece(NamedTuple):
    direction: int
    length: float  # m
    kappa_start: float  # 1/m, curvature varies linearly (a clothoid) to kappa_end
    kappa_end: float


def _line(length: float, direction: int = 1) -> _Piece:
    return _Piece(direction, length, 0.0, 0.0)


def _turn(angle: float, radius: float, ramp: float, direction: int = 1) -> list[_Piece]:
    """A turn by `angle` [rad] (CCW > 0): clothoid up over `ramp` m, arc of `radius`, clothoid down."""
    kappa = math.copysign(1.0 / radius, angle)
    arc = abs(angle) * radius - ramp  # each ramp turns kappa*ramp/2
    if arc < 0.0:
        raise ValueError("turn too short for its ramps")
    return [_Piece(direction, ramp, 0.0, kappa), _Piece(direction, arc, kappa, kappa),
            _Piece(direction, ramp, kappa, 0.0)]


def _pieces_to_waypoints(pieces: Sequence[_Piece], spacing: float = 0.2,
                         start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, float]:
    """Integrate curvature pieces (dheading/ds = kappa) into waypoints and per-waypoint directions."""
    x, y, heading = start
    points = [(x, y)]
    directions = []
    step = 0.005
    for piece in pieces:
        chunks = max(1, math.ceil(piece.length / spacing))
        substeps = max(1, math.ceil(piece.length / chunks / step))
        h = piece.length / (chunks * substeps)
        rate = (piece.kappa_end - piece.kappa_start) / piece.length
        travelled = 0.0
        for _ in range(chunks):
            for _ in range(substeps):
                mid = travelled + 0.5 * h
                mid_heading = heading + piece.kappa_start * mid + 0.5 * rate * mid * mid
                x += piece.direction * h * math.cos(mid_heading)
                y += piece.direction * h * math.sin(mid_heading)
                travelled += h
            points.append((x, y))
            directions.append(piece.direction)
        heading += piece.kappa_start * piece.length + 0.5 * rate * piece.length**2
    directions.append(directions[-1])
    return np.array(points), np.array(directions), heading


def _fork_reach(plant: PlantParams) -> float:
    """Front axle to fork tip [m]: the heel offset plus the fork length."""
    return -plant.fork_heel_x + plant.fork_length


def _quintic_blend(xi: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero slope and zero second derivative at both ends (curvature-continuous lane change)."""
    return xi**3 * (10.0 - 15.0 * xi + 6.0 * xi**2)


# ISO 3888-1 double lane change: sections 15/30/25/25/15 m, lateral offset 3.5 m, scaled to a
# forklift: lengths x0.3, offset x0.5.
ISO3888_SECTIONS = (15.0, 30.0, 25.0, 25.0, 15.0)
ISO3888_OFFSET = 3.5
DLC_LENGTH_SCALE = 0.3
DLC_OFFSET_SCALE = 0.5


def _double_lane_change() -> np.ndarray:
    entry, change, side, back, exit_ = (DLC_LENGTH_SCALE * length for length in ISO3888_SECTIONS)
    offset = DLC_OFFSET_SCALE * ISO3888_OFFSET
    x = np.linspace(0.0, entry + change + side + back + exit_, 166)
    y = np.zeros_like(x)
    rise = (x > entry) & (x < entry + change)
    y[rise] = offset * _quintic_blend((x[rise] - entry) / change)
    y[(x >= entry + change) & (x <= entry + change + side)] = offset
    fall_start = entry + change + side
    fall = (x > fall_start) & (x < fall_start + back)
    y[fall] = offset * (1.0 - _quintic_blend((x[fall] - fall_start) / back))
    return np.column_stack([x, y])


def _figure_eight() -> np.ndarray:
    """Lemniscate of Bernoulli (curvature 3*r/a^2, at most 3/a at the lobe tips, 0 at the crossing),
    starting at the crossing, rotated to head east there."""
    a = 9.0
    t = np.linspace(0.5 * np.pi, 2.5 * np.pi, 321)
    scale = a / (1.0 + np.sin(t) ** 2)
    x, y = scale * np.cos(t), scale * np.sin(t) * np.cos(t)
    rotation = -math.atan2(y[1] - y[0], x[1] - x[0])
    c, s = math.cos(rotation), math.sin(rotation)
    return np.column_stack([c * x - s * y, s * x + c * y])


def _builtin(name: str, settings: SpeedProfileSettings, plant: PlantParams) -> Path:
    if name == "straight":
        xy, dirs, _ = _pieces_to_waypoints([_line(20.0)], spacing=1.0)
        return Path.from_waypoints(xy, dirs, name, settings)
    if name == "s_curve":
        kappa = 1.0 / 5.0
        pieces = [_line(3.0), _Piece(1, 1.5, 0.0, kappa), _Piece(1, 3.74, kappa, kappa),
                  _Piece(1, 3.0, kappa, -kappa), _Piece(1, 3.74, -kappa, -kappa),
                  _Piece(1, 1.5, -kappa, 0.0), _line(3.0)]
        xy, dirs, _ = _pieces_to_waypoints(pieces)
        return Path.from_waypoints(xy, dirs, name, settings)
    if name == "aisle_turn_90":
        xy, dirs, _ = _pieces_to_waypoints([_line(4.0), *_turn(math.pi / 2, 2.5, 1.0), _line(4.0)])
        return Path.from_waypoints(xy, dirs, name, settings)
    if name == "double_lane_change":
        return Path.from_waypoints(_double_lane_change(), None, name, settings)
    if name == "figure_eight":
        return Path.from_waypoints(_figure_eight(), None, name, settings)
    reach = _fork_reach(plant)
    if name == "pallet_approach":
        # Forward, a 90-degree left turn out of the aisle, then a straight line-up onto the pallet.
        pieces = [_line(5.0), *_turn(math.pi / 2, 2.5, 1.0), _line(5.0)]
    else:  # reverse_to_pallet: forward past the pallet, cusp, reverse-turn to face it, cusp, forward in.
        pieces = [_line(12.0), _line(1.0, -1), *_turn(math.pi / 2, 2.5, 1.0, -1), _line(1.0, -1),
                  _line(5.0)]
    xy, dirs, end_heading = _pieces_to_waypoints(pieces)
    pallet = (float(xy[-1, 0] + reach * math.cos(end_heading)),
              float(xy[-1, 1] + reach * math.sin(end_heading)), float(wrap_angle(end_heading)))
    return Path.from_waypoints(xy, dirs, name, settings, pallet=pallet)


def _read_waypoint_file(file: FilePath) -> tuple[Any, Any]:
    if file.suffix.lower() == ".json":
        data = json.loads(file.read_text())
        return data["waypoints"], data.get("directions")
    rows = [row for row in csv.reader(file.read_text().splitlines()) if row and any(c.strip() for c in row)]
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # header
    xy = [(float(row[0]), float(row[1])) for row in rows]
    directions = [int(float(row[2])) for row in rows] if rows and len(rows[0]) >= 3 else None
    return xy, directions


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_path(spec: str, settings: SpeedProfileSettings | None = None, plant: PlantParams | None = None) -> Path:
    """A built-in path by name, or waypoints from a .csv (columns x, y[, direction]; optional header)
    or .json ({"waypoints": [[x, y], ...], "directions": [...]}) file; directions as in
    Path.from_waypoints. plant gives the fork reach that places the pallet of the approach paths
    (default PlantParams())."""
    settings = settings or SpeedProfileSettings()
    plant = plant or PlantParams()
    path = _load(spec, settings, plant)
    path.update_load(plant, 0.0, plant.fork_height_min)  # empty, forks lowered until told otherwise
    return path


def _load(spec: str, settings: SpeedProfileSettings, plant: PlantParams) -> Path:
    if spec in BUILTIN_PATHS:
        return _builtin(spec, settings, plant)
    file = FilePath(str(spec))
    if file.suffix.lower() not in (".csv", ".json") or not file.is_file():
        raise ParameterError("path", spec, PATH_ALLOWED)
    try:
        xy, directions = _read_waypoint_file(file)
    except (OSError, ValueError, KeyError, IndexError, TypeError) as error:
        raise ParameterError("path", spec, f"{PATH_ALLOWED} ({error})") from error
    return Path.from_waypoints(xy, directions, file.stem, settings)
