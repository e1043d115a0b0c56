"""PathMPPI's critics (the table of controllers/mppi/__init__.py) and what they look at: the path's
direction segment as float32 arrays, and the context of one control period."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..obstacles import FLOAT, Costmap, Footprint
from ..path import Path, wrap_angle
from .model import Rollouts
from .settings import CriticWeights, PathMPPISettings


class SegmentGeometry:
    """One direction segment of the path as float32 arrays for vectorised look-ups.

    Samples are uniform in arc length; chords (dx, dy) and their unit vectors (tx, ty) point along
    increasing s, the direction of travel. free[i]: the truck's footprint, posed on the path at
    sample i, clears the obstacles (Nav2 tests the path point's cost; a forklift is long)."""

    def __init__(self, path: Path, segment: int, costmap: Costmap | None, footprint: Footprint,
                 lookahead: float) -> None:
        first, last = path.segment_bounds(segment)
        sl = slice(first, last + 1)
        self.segment = segment
        self.first, self.last = first, last
        self.direction = int(path.direction[first])
        self.s_first, self.s_last = float(path.s[first]), float(path.s[last])
        self.spacing = (self.s_last - self.s_first) / (last - first)
        self.x = path.x[sl].astype(FLOAT)
        self.y = path.y[sl].astype(FLOAT)
        dx, dy = np.diff(path.x[sl]), np.diff(path.y[sl])
        chord = np.hypot(dx, dy)
        # One more chord than needed (a copy of the last) so index n-1 with weight 0 is valid.
        self.dx, self.dy = np.append(dx, dx[-1]).astype(FLOAT), np.append(dy, dy[-1]).astype(FLOAT)
        self.tx, self.ty = (np.append(dx / chord, dx[-1] / chord[-1]).astype(FLOAT),
                            np.append(dy / chord, dy[-1] / chord[-1]).astype(FLOAT))
        if costmap is None:
            self.free = np.ones(last - first + 1, dtype=bool)
        else:
            _, near, lethal = footprint.check(costmap, self.x, self.y, path.heading[sl].astype(FLOAT), 0.0)
            self.free = ~(near | lethal)
        self.end_xy = (float(path.x[last]), float(path.y[last]))
        self.end_heading = float(path.heading[last])
        self.lookahead = lookahead
        self.refresh_speed(path)

    def refresh_speed(self, path: Path) -> None:
        """Read the path's speed profile again (it changes with the load, Path.update_load)."""
        samples = path.s[self.first:self.last + 1].tolist()
        # |reference speed| at each sample (the acceleration envelope read `lookahead` ahead).
        self._reference = [abs(path.reference_speed(s, self.segment, self.lookahead)) for s in samples]
        self.speed_limit = np.array(self._reference + self._reference[-1:], dtype=FLOAT)  # one extra, as dx

    def index(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(i, w): sample index and weight of arc length s [m] (clamped to the segment)."""
        u = (s - FLOAT(self.s_first)) * FLOAT(1.0 / self.spacing)
        np.clip(u, 0.0, FLOAT(self.last - self.first), out=u)
        whole = np.floor(u)
        return whole.astype(np.intp), u - whole

    def point(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i, w = self.index(s)
        return self.x[i] + w * self.dx[i], self.y[i] + w * self.dy[i], i

    def profile_schedule(self, s0: float, steps: int, dt: float, speeds: list[float] | None = None) -> np.ndarray:
        """(steps,) arc length [m] the speed profile reaches from s0 at the end of each step of dt
        (Euler): where the truck would be if it drove the profile from here. speeds, if given, gets
        the profile's |speed| [m/s] during each step."""
        reference, s_first, s_last, inv = self._reference, self.s_first, self.s_last, 1.0 / self.spacing
        last = len(reference) - 1
        s = min(max(s0, s_first), s_last)
        schedule = []
        for _ in range(steps):
            u = (s - s_first) * inv
            i = min(int(u), last - 1)
            speed = reference[i] + (u - i) * (reference[i + 1] - reference[i])
            if speeds is not None:
                speeds.append(speed)
            s = min(s + speed * dt, s_last)
            schedule.append(s)
        return np.array(schedule, dtype=FLOAT)

    def first_free_from(self, s: float) -> float:
        """The arc length of the first free sample at or after s (the segment's end if none)."""
        i = int(min(max(round((s - self.s_first) / self.spacing), 0), self.last - self.first))
        free = np.flatnonzero(self.free[i:])
        return self.s_first + (i + free[0]) * self.spacing if free.size else self.s_last


class PathMatch(NamedTuple):
    """The strided rollout poses matched to the path: foot arc length, distance, whether the matched
    sample is free of obstacles, and the profile speed there. (T', K) each."""

    s: np.ndarray
    distance: np.ndarray
    free: np.ndarray
    speed_limit: np.ndarray


@dataclass
class CriticContext:
    """What the critics know besides the rollouts, for one control period."""

    segment: SegmentGeometry
    pose: tuple[float, float, float]  # measured front-axle pose
    s0: float  # m, the truck's foot point on the path
    distance_to_stop: float  # m, along the path to the segment's end (cusp or path end)
    target_s: float  # m, where the speed profile puts the truck at the horizon's end (first free sample)
    target_xy: tuple[float, float]  # m, the path point there
    schedule_x: np.ndarray  # (T',) m, where the profile puts the truck at the strided poses' times,
    schedule_y: np.ndarray  # the last one at the target
    schedule_free: np.ndarray  # (T',) bool: that path sample is free (the target always is)
    blocked_ahead: bool  # obstacles block the path ahead (PathAlignCritic.max_blocked_ratio)
    stride: int  # critics that look at poses look at every stride-th one (ending at the last)
    settings: PathMPPISettings
    costmap: Costmap | None
    footprint: Footprint
    _match: tuple[Rollouts, PathMatch] | None = None

    @property
    def direction(self) -> int:
        return self.segment.direction

    def strided(self, array: np.ndarray) -> np.ndarray:
        """Every stride-th row of a (T, ...) array, the last one included."""
        return array[(len(array) - 1) % self.stride::self.stride]

    def path_match(self, rollouts: Rollouts) -> PathMatch:
        """The foot points of the strided poses: first guess s0 + the arc travelled, then one
        Gauss-Newton step along the chord (cached for the other critics of these rollouts)."""
        if self._match is None or self._match[0] is not rollouts:
            seg = self.segment
            px, py = self.strided(rollouts.x), self.strided(rollouts.y)
            s = self.strided(rollouts.progress) + FLOAT(self.s0)
            rx, ry, i = seg.point(s)
            s += (px - rx) * seg.tx[i] + (py - ry) * seg.ty[i]
            rx, ry, i = seg.point(s)
            self._match = rollouts, PathMatch(s, _distance(px - rx, py - ry), seg.free[i], seg.speed_limit[i])
        return self._match[1]


# --- critics ---------------------------------------------------------------------------------------------------
class Critic(ABC):
    """A weighted cost per rollout. Subclasses set `name` (the weight's name in CriticWeights)."""

    name: str = ""

    def __init__(self, weight: float) -> None:
        self.weight = weight

    @abstractmethod
    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        """Weighted cost of each rollout, shape (K,)."""


class PathAlignCritic(Critic):
    """Mean distance of the strided poses to the path; poses matched to blocked samples skipped.

    Off while obstacles block the path ahead (context.blocked_ahead: more than max_blocked_ratio of
    the samples from the truck to check_distance ahead, or to the path-follow target if that is
    farther; Nav2's max_path_occupancy_ratio and occupancy_check_min_distance): then the way around
    matters, not the path."""

    name = "path_align"
    max_blocked_ratio = 0.07
    check_distance = 2.0  # m

    @classmethod
    def blocked_ahead(cls, segment: SegmentGeometry, s0: float, target_s: float) -> bool:
        first, last = segment.index(np.array([s0, max(s0 + cls.check_distance, target_s)], dtype=FLOAT))[0]
        blocked = np.count_nonzero(~segment.free[first:last + 1])
        return bool(blocked > 2 and blocked > cls.max_blocked_ratio * (last - first + 1))

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.blocked_ahead:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        match = context.path_match(rollouts)
        counted = match.free.sum(axis=0)
        total = np.where(match.free, match.distance, FLOAT(0.0)).sum(axis=0)
        return self.weight * total / np.maximum(counted, 1)


class PathFollowCritic(Critic):
    """Mean distance of the strided poses to where the speed profile puts the truck at their times,
    the last one to the horizon's target; schedule points on blocked samples skipped, and only the
    last one counted while obstacles block the path ahead (Nav2: the last pose to its target)."""

    name = "path_follow"

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.blocked_ahead:
            tx, ty = context.target_xy
            return self.weight * _distance(rollouts.x[-1] - FLOAT(tx), rollouts.y[-1] - FLOAT(ty))
        distance = _distance(context.strided(rollouts.x) - context.schedule_x[:, None],
                             context.strided(rollouts.y) - context.schedule_y[:, None])
        free = context.schedule_free
        return self.weight * distance[free].mean(axis=0)


class PathAngleCritic(Critic):
    """When the truck's travel heading points away from the target by more than max_angle: the
    last pose's travel-heading error to the target (0 otherwise)."""

    name = "path_angle"
    max_angle = math.pi / 4  # Nav2's max_angle_to_furthest
    threshold = 0.5  # m from the stop point: off there (Nav2's threshold_to_consider)

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.distance_to_stop < self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        tx, ty = context.target_xy
        x, y, yaw = context.pose
        reverse = math.pi if context.direction < 0 else 0.0
        if abs(wrap_angle(math.atan2(ty - y, tx - x) - yaw - reverse)) < self.max_angle:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        bearing = np.arctan2(FLOAT(ty) - rollouts.y[-1], FLOAT(tx) - rollouts.x[-1])
        return self.weight * np.abs(_wrap(bearing - rollouts.yaw[-1] - FLOAT(reverse)))


class GoalCritic(Critic):
    """Within threshold of the stop point: mean distance of the strided poses to it."""

    name = "goal"
    threshold = 1.4  # m along the path, Nav2's threshold_to_consider

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.distance_to_stop > self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        gx, gy = context.segment.end_xy
        distance = _distance(context.strided(rollouts.x) - FLOAT(gx), context.strided(rollouts.y) - FLOAT(gy))
        return self.weight * distance.mean(axis=0)


class GoalAngleCritic(Critic):
    """Within threshold of the stop point: mean heading error to the path heading there."""

    name = "goal_angle"
    threshold = 0.5  # m, Nav2's threshold_to_consider

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.distance_to_stop > self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        error = _wrap(context.strided(rollouts.yaw) - FLOAT(context.segment.end_heading))
        return self.weight * np.abs(error).mean(axis=0)


class ObstacleCritic(Critic):
    """Footprint against the costmap at the strided poses (Nav2's CostCritic with consider_footprint).

    A lethal pose costs the rollout collision_cost; a pose within spacing/2 (footprint_sample_spacing)
    critical_cost; a clear one exp(-cost_scaling*clearance) within inflation_radius (not within near_goal_distance
    of the stop point, where the goal may well sit next to obstacles). The costs are averaged
    over the poses and weighted; collision_cost is added unweighted."""

    name = "obstacle"
    near_goal_distance = 0.5  # m, Nav2's near_goal_distance

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        st = context.settings
        if context.costmap is None:  # no obstacles: default_critics leaves this critic out
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        x, y, yaw = context.strided(rollouts.x), context.strided(rollouts.y), context.strided(rollouts.yaw)
        clearance, near, lethal = context.footprint.check(context.costmap, x, y, yaw, st.inflation_radius)
        if context.distance_to_stop > self.near_goal_distance:
            pose_cost = np.where(clearance < FLOAT(st.inflation_radius),
                                 np.exp(FLOAT(-st.cost_scaling) * np.maximum(clearance, FLOAT(0.0))), FLOAT(0.0))
        else:
            pose_cost = np.zeros_like(clearance)
        pose_cost = np.where(near, FLOAT(st.critical_cost), pose_cost)
        return self.weight * pose_cost.mean(axis=0) + np.where(lethal.any(axis=0), st.collision_cost, 0.0)


class ConstraintCritic(Critic):
    """sum_t dt * (speed beyond [speed_min, speed_max] + |v| beyond the lateral-acceleration limit
    sqrt(a_lat * L / |tan delta|)) [m]."""

    name = "constraint"

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        st = context.settings
        v = rollouts.speed
        excess = np.maximum(v - FLOAT(st.speed_max), FLOAT(0.0)) + np.maximum(FLOAT(st.speed_min) - v, FLOAT(0.0))
        with np.errstate(divide="ignore"):  # straight ahead the limit is infinite
            speed_limit = np.sqrt(FLOAT(st.lateral_accel_max) / np.abs(rollouts.curvature))
        excess += np.maximum(np.abs(v) - speed_limit, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt) * excess.sum(axis=0)


class PathSpeedCritic(Critic):
    """sum over the strided poses of stride*dt * speed reference above the path's speed profile at
    the foot point [m] (a forklift addition: the profile carries the tip-over, approach and stop
    limits; like PathLQR, the reference is held to it, and the speed loop's lag stays below)."""

    name = "path_speed"

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        match = context.path_match(rollouts)
        excess = np.maximum(np.abs(context.strided(rollouts.speed_ref)) - match.speed_limit, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt * context.stride) * excess.sum(axis=0)


class PreferForwardCritic(Critic):
    """sum_t dt * speed against the segment's direction [m], farther than threshold from the stop."""

    name = "prefer_forward"
    threshold = 0.5  # m, Nav2's threshold_to_consider

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        if context.distance_to_stop < self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        against = np.maximum(FLOAT(-context.direction) * rollouts.speed, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt) * against.sum(axis=0)


class TwirlingCritic(Critic):
    """Mean |yaw rate| [rad/s]."""

    name = "twirling"

    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        return self.weight * np.abs(rollouts.yaw_rate).mean(axis=0)


CRITICS: tuple[type[Critic], ...] = (PathAlignCritic, PathFollowCritic, PathAngleCritic, GoalCritic,
                                     GoalAngleCritic, ObstacleCritic, ConstraintCritic, PathSpeedCritic,
                                     PreferForwardCritic, TwirlingCritic)


def default_critics(weights: CriticWeights, with_obstacles: bool) -> list[Critic]:
    """One instance of every registered critic whose weight is > 0 (the obstacle critic only with a costmap)."""
    critics = []
    for cls in CRITICS:
        weight = getattr(weights, cls.name)
        if weight > 0.0 and (cls is not ObstacleCritic or with_obstacles):
            critics.append(cls(weight))
    return critics


def _distance(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """sqrt(dx^2 + dy^2); np.hypot is five times slower in float32."""
    return np.sqrt(dx * dx + dy * dy)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + FLOAT(math.pi)) % FLOAT(2.0 * math.pi) - FLOAT(math.pi)
