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
from dataclasses import dataclass, fields
from pathlib import Path as FilePath
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from forklift_cosim.plant import linearise
from forklift_cosim.plant.params import GRAVITY, ParameterError, PlantParams

from .tracker_settings import check_finite, nested, setting

BUILTIN_PATHS = ("straight", "s_curve", "aisle_turn_90", "double_lane_change", "figure_eight",
                 "pallet_approach", "reverse_to_pallet")

PATH_ALLOWED = f"a built-in path name ({', '.join(BUILTIN_PATHS)}) or a readable .csv/.json file"


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class SpeedProfileSettings:
    """Limits that shape a path's speed profile, and its sample spacing. SI units.

    The curvature limit is v <= sqrt(a_lat/|kappa|), a_lat the smaller of lateral_accel_max and
    the tip-over limit of the truck as loaded (tip_lateral_accel: payload and fork height, the
    tilted tipping axis, braking at decel_max in the curve), which Path.update_load applies online.
    """

    cruise_speed: float = setting(1.5, "m/s", "speed profile: forward cruise speed", min=0.0)
    reverse_speed: float = setting(0.8, "m/s", "speed profile: reverse speed", min=0.0)
    lateral_accel_max: float = setting(0.8, "m/s2", "speed profile: lateral acceleration limit", min=0.0)
    accel_max: float = setting(0.5, "m/s2", "speed profile: acceleration limit", min=0.0,
                               fmu_name="profile_accel_max")
    decel_max: float = setting(0.6, "m/s2", "speed profile: braking limit (with accel_max, the longitudinal "
                               "margin of the tip-over limit)", min=0.0, fmu_name="profile_decel_max")
    approach_speed: float = setting(0.3, "m/s", "speed profile: final approach speed", min=0.0)
    approach_distance: float = setting(1.5, "m", "speed profile: length of the final approach", min=0.0)
    tip_safety: float = setting(0.7, "1", "speed profile: fraction of the tip-over speed allowed", min=0.0,
                                max=1.0)
    sample_spacing: float = setting(0.03, "m", "speed profile: arc length between path samples", min=0.005,
                                    max=0.2)

    def validate(self) -> None:
        check_finite(self, (f.name for f in fields(self)), positive=True)
        if self.tip_safety > 1.0:
            raise ParameterError("tip_safety", self.tip_safety, "(0, 1]")
        slowest = min(self.cruise_speed, self.reverse_speed)
        if self.approach_speed > slowest:
            raise ParameterError("approach_speed", self.approach_speed,
                                 f"<= cruise_speed and reverse_speed ({slowest:g} m/s)")
        if not 0.005 <= self.sample_spacing <= 0.2:
            raise ParameterError("sample_spacing", self.sample_spacing, "[0.005, 0.2] m")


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


def tip_lateral_accel(plant: PlantParams, payload_mass: float, fork_height: float, longitudinal_accel: float,
                      safety: float) -> float:
    """Lateral acceleration [m/s^2] the speed profile allows against tipping: safety^2 times the plant's
    own limit (plant.linearise.tip_lateral_accel: the tilted axis of the stability triangle, payload and
    fork height), with longitudinal_accel [m/s^2] of inertial load towards the steer wheel as the margin
    (accelerating forwards, or braking in reverse, narrows the triangle under the CoG). A speed safety
    factor s on v = sqrt(a_y R) is s^2 on a_y. 0 when that acceleration alone would tip the truck."""
    limit = linearise.tip_lateral_accel(plant, payload_mass, fork_height, accel=longitudinal_accel)
    return safety**2 * max(limit, 0.0)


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


class _Segment(NamedTuple):
    first: int  # first sample index
    last: int  # last sample index (inclusive)
    s_first: float
    spacing: float
    direction: int


class Path:
    """A reference path sampled uniformly in arc length per direction segment. Arrays are read-only.

    Attributes: s, x, y, heading, curvature, direction, speed (numpy arrays), length, name,
    pallet ((x, y, heading) of the pallet face the forks enter, or None), settings,
    lateral_accel_limit (the profile's a_lat [m/s^2]: lateral_accel_max, or the tip-over limit of the
    load set by update_load; speed is rebuilt when it changes).
    Build one with Path.from_waypoints or load_path.
    """

    FAR_DISTANCE = 1.0  # m: beyond this the windowed projection double-checks with a segment-wide search
    WINDOW = 100  # samples the windowed search may walk per call

    def __init__(self, s, x, y, heading, curvature, direction, segments: Sequence[_Segment],
                 settings: SpeedProfileSettings, name: str, pallet=None):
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
        self.braking_limit = math.inf  # m/s^2, the forward tip's (update_load)
        self.tip_lateral_limit = math.inf  # m/s^2, the tip-over part of lateral_accel_limit (update_load)
        self.sway_yaw_accel = self.authority_yaw_accel = math.inf  # rad/s^2, join_speed's (update_load)
        self._set_lateral_accel(settings.lateral_accel_max)

    # Hysteresis of update_load: a tighter limit is applied once it is 0.2 % tighter (well inside
    # tip_safety), a looser one once 2 % looser, so raising the forks does not rebuild every step.
    TIGHTER, LOOSER = 0.002, 0.02

    def _set_lateral_accel(self, lateral_accel: float) -> None:
        self.lateral_accel_limit = float(lateral_accel)
        accel, brake = self._speed_envelopes()
        self.speed = self.direction * np.minimum(accel, brake)
        self.speed.flags.writeable = False
        self._accel, self._brake = accel.tolist(), brake.tolist()

    def update_load(self, plant: PlantParams, payload_mass: float, fork_height: float) -> bool:
        """Apply the tip-over limit of the truck as loaded now (tip_lateral_accel) to the profile.

        The profile's lateral-acceleration limit becomes min(lateral_accel_max, tip limit) at this
        payload [kg] and fork height [m]; True when the profile changed (with hysteresis). The one
        limit PathLQR, PathMPPI and PathPID share. The braking limit (braking_limit) likewise becomes
        tip_safety^2 times the deceleration that tips the truck forward (linearise.tip_braking_decel)."""
        st = self.settings
        # The worst longitudinal case in a curve: the larger of the profile's accel and brake limits.
        margin = max(st.accel_max, st.decel_max)
        self.tip_lateral_limit = tip_lateral_accel(plant, payload_mass, fork_height, margin, st.tip_safety)
        limit = min(st.lateral_accel_max, self.tip_lateral_limit)
        # Forward tip about the front axle: braking forward (accelerating in reverse) at most tip_safety^2
        # of the deceleration that tips the loaded truck (issue 25: 1500 kg at 2.5 m tips at 0.85 m/s^2).
        braking = st.tip_safety**2 * linearise.tip_braking_decel(plant, payload_mass, fork_height)
        # Yaw authority: the steer wheel's grip, with the load that braking in the curve moves off it
        # (1500 kg at 2.5 m braking at 0.6 m/s^2 leaves it 0.94 of its 3.2 kN), the same safety fraction.
        grip = linearise.steer_grip_lateral_accel(plant, payload_mass, fork_height, -min(st.decel_max, braking))
        limit = min(limit, st.tip_safety**2 * grip)
        limit = max(limit, 1e-3)  # a truck that would tip braking straight ahead still creeps on straights
        self._join_limits(plant, payload_mass, fork_height)
        if self._unchanged(self.lateral_accel_limit, limit) and self._unchanged(self.braking_limit, braking):
            return False
        self.braking_limit = braking
        self._set_lateral_accel(limit)
        return True

    def steer_bound(self, v: float, wheelbase: float) -> float:
        """|delta| [rad] at which a turn at speed v [m/s] reaches the tip-over limit of the truck as loaded,
        v^2 tan|delta| / L = tip_lateral_limit (the bound PathMPC's plan keeps, soft): a truck joining its
        path from far off turns in no harder than its load allows (issue 25: LTR 1.0 from 1 m off at 30 deg)."""
        return math.atan(self.tip_lateral_limit * wheelbase / max(v * v, 1e-9))

    def _join_limits(self, plant: PlantParams, payload_mass: float, fork_height: float) -> None:
        """The two limits of a joining truck's speed (join_speed), from the truck as loaded:
        - the tail's sway: the CoG sits cg_x behind the front axle, so a yaw acceleration r' swings it
          sideways at cg_x |r'|, at most tip_lateral_limit (§10: the tail moves first);
        - yaw authority: about the front axle (its stiff, heavily loaded tyres hold it) the steer tyre
          alone accelerates the yaw, F_r L = I_A r' with I_A = I_z + m cg_x^2, and it grips at most
          mu N_r. Near the path (delta ~ 0) the steer swinging at its slew asks r' = v delta' / L, so
          v <= tip_safety mu N_r L^2 / (I_A delta'); force is linear in v there, so tip_safety is the
          fraction of that speed, as of the tip-over speed. At rated load with the forks at 2.5 m the
          steer wheel carries 9 % of the weight against the load's yaw inertia: 0.35 m/s at 3 rad/s
          (empty: 1.8, above the sway's 0.97). Measured (the envelope's 1 m, 30 deg start, loaded forks
          high): joining at 1.5 m/s the steer tyre ran at 95-100 % of its grip, the truck overshot the
          path by 12 cm and hunted with the tyre saturated; the linear design model knows no grip."""
        st = self.settings
        cg_x = plant.cg_x(payload_mass)
        self.sway_yaw_accel = self.tip_lateral_limit / cg_x if cg_x > 0.0 else math.inf  # rad/s^2
        inertia = plant.yaw_inertia(payload_mass) + plant.mass_total(payload_mass) * cg_x**2
        steer_load = plant.axle_loads(payload_mass, fork_height)[1]
        self.authority_yaw_accel = (st.tip_safety * plant.friction_coefficient * steer_load * plant.wheelbase
                                    / inertia)  # rad/s^2

    def join_speed(self, steer: float, wheelbase: float, steer_rate: float) -> float:
        """Speed [m/s] of a truck joining its path from far off, the steer swinging at steer_rate [rad/s] from
        steer [rad], a rear-steer truck's yaw accelerating at r' = v sec^2(delta) delta' / L (_join_limits):
        no faster than the sway of its tail at the tip-over limit allows (measured: the empty truck unwinding
        its steer at the axis' 3 rad/s at 1.07 m/s, a 1 m, 30 deg join, swung its CoG at 2.9 m/s^2, LTR 1.0),
        nor than its steer tyre's grip gives the yaw authority for near the path."""
        sway = self.sway_yaw_accel * wheelbase * math.cos(steer) ** 2 / steer_rate
        return min(sway, self.authority_yaw_accel * wheelbase / steer_rate)

    def join_speed_command(self, speed_ref: float, v: float, steer: float, wheelbase: float,
                           steer_rate: float) -> float:
        """speed_ref [m/s] capped at join_speed, but no lower than the measured |v| less what the profile's
        braking limit takes off in JOIN_BRAKING_TIME: the cap is approached braking at about that limit, not by
        a step the speed loop would brake hard to follow (c10: a step from 0.96 to 0.54 m/s tipped a raised
        load forward, LTR 1.02)."""
        braking = min(self.settings.decel_max, self.braking_limit)
        floor = max(abs(v) - braking * self.JOIN_BRAKING_TIME, 0.0)
        cap = max(self.join_speed(steer, wheelbase, steer_rate), floor)
        return math.copysign(min(abs(speed_ref), cap), speed_ref)

    # s: the speed error the default speed PI (kp 600 A/(m/s), 12 N/A) turns into about the braking limit
    # on the loaded truck: 0.5 s x 0.4 m/s^2 x 600 A/(m/s) x 12 N/A / 3.8 t = 0.38 m/s^2.
    JOIN_BRAKING_TIME = 0.5

    def _unchanged(self, current: float, limit: float) -> bool:
        """Within the hysteresis band of current (TIGHTER, LOOSER)."""
        return current * (1.0 - self.TIGHTER) <= limit <= current * (1.0 + self.LOOSER)

    # --- construction ----------------------------------------------------------------------------------
    @classmethod
    def from_waypoints(cls, xy, directions=None, name: str = "custom",
                       settings: SpeedProfileSettings = SpeedProfileSettings(),
                       smoothing: float = 0.0, pallet=None) -> "Path":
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
            segments.append(_Segment(index, index + count - 1, s_start,
                                     samples["s"][-1] / (count - 1), direction))
            columns["s"].extend(s_start + samples["s"])
            for key in ("x", "y", "heading", "curvature"):
                columns[key].extend(samples[key])
            columns["direction"].extend([direction] * count)
            s_start += samples["s"][-1]
        heading = np.unwrap(np.array(columns["heading"]))
        return cls(columns["s"], columns["x"], columns["y"], heading, columns["curvature"],
                   columns["direction"], segments, settings, name, pallet)

    def _speed_envelopes(self):
        """Unsigned speed envelopes: (accelerating from each segment's start, braking to each segment's end).

        The profile is their minimum. The tracker looks ahead on the first and not on the second,
        so a truck at rest gets a non-zero reference yet still stops at the end, not short of it.
        """
        st = self.settings
        kappa = np.abs(self.curvature)
        with np.errstate(divide="ignore"):
            radius = 1.0 / kappa
        cap = np.sqrt(self.lateral_accel_limit * radius)
        cap = np.minimum(cap, np.where(self.direction > 0, st.cruise_speed, st.reverse_speed))
        cap = np.where(self.s >= self.length - st.approach_distance, np.minimum(cap, st.approach_speed), cap)
        accel = cap.copy()
        brake = cap.copy()
        for seg in self._segments:
            # the forward tip bounds braking forwards and speeding up in reverse (the load ahead)
            forward = seg.direction > 0
            accel_max = st.accel_max if forward else min(st.accel_max, self.braking_limit)
            decel_max = min(st.decel_max, self.braking_limit) if forward else st.decel_max
            accel[seg.first] = 0.0
            for i in range(seg.first + 1, seg.last + 1):
                accel[i] = min(cap[i], math.sqrt(accel[i - 1] ** 2 + 2.0 * accel_max * seg.spacing))
            brake[seg.last] = 0.0
            for i in range(seg.last - 1, seg.first - 1, -1):
                brake[i] = min(cap[i], math.sqrt(brake[i + 1] ** 2 + 2.0 * decel_max * seg.spacing))
        return accel, brake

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

    def reference_speed(self, s: float, segment: int, lookahead: float) -> float:
        """Signed speed command [m/s] at arc length s [m]: the acceleration envelope `lookahead` [m]
        ahead (within the segment) and the braking envelope at s, so it starts from rest and stops on the end.
        The envelope ahead counts only where it is higher than here: where the profile's cap drops (the
        final approach, a bend) the braking envelope brings the speed down, and the look ahead would
        step the command down by the difference (issue 25: 0.6 to 0.3 m/s at once 1.8 m before the
        end, a braking step that tipped a raised load forward, LTR 1.25)."""
        seg = self._segments[segment]
        i, w = self._locate(seg, s + lookahead)
        accel = self._lerp(self._accel, i, w)
        i, w = self._locate(seg, s)
        accel = max(accel, self._lerp(self._accel, i, w))
        return seg.direction * min(accel, self._lerp(self._brake, i, w))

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
    def _nearest_in(self, seg: _Segment, x: float, y: float) -> int:
        sl = slice(seg.first, seg.last + 1)
        return seg.first + int(np.argmin((self.x[sl] - x) ** 2 + (self.y[sl] - y) ** 2))

    def _foot(self, seg_index: int, seg: _Segment, i: int, x: float, y: float) -> Projection:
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

    def _locate(self, seg: _Segment, s: float) -> tuple[int, float]:
        """Sample index a and weight w of arc length s within a segment (clamped), uniform spacing."""
        u = (s - seg.s_first) / seg.spacing
        if u <= 0.0:
            return seg.first, 0.0
        a = seg.first + int(u)
        if a >= seg.last:
            return seg.last - 1, 1.0
        return a, u - (a - seg.first)

    @staticmethod
    def _lerp(values: list, a: int, w: float) -> float:
        return values[a] + w * (values[a + 1] - values[a])


def _short(value) -> str:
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


def _pieces_to_waypoints(pieces: Sequence[_Piece], spacing: float = 0.2, start=(0.0, 0.0, 0.0)):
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


def _double_lane_change():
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


def _figure_eight():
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


def _read_waypoint_file(file: FilePath):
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
