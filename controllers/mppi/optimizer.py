"""PathMPPI's optimizer: the tracker's control period (noise, bound, roll out, cost, softmax, average,
smooth, send, shift; controllers/mppi/__init__.py) and its state."""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import numpy as np

from forklift_cosim.plant.params import ParameterError, PlantParams

from ..obstacles import FLOAT, Costmap, Footprint, parse_obstacles
from ..path import Projection
from ..tracker_core import TrackerCore
from .critics import Critic, CriticContext, PathAlignCritic, SegmentGeometry, default_critics
from .model import ForkliftModel
from .settings import PathMPPISettings

SAVITZKY_GOLAY = np.array([-21.0, 14.0, 39.0, 54.0, 59.0, 54.0, 39.0, 14.0, -21.0]) / 231.0
SAVITZKY_GOLAY_HISTORY = 4  # controls sent before the sequence that pad the filter in front
# rad: beyond this heading error the truck is joining its path and keeps to Path.join_speed, as PathLQR and
# PathMPC do beyond their heading allowance (PathLQRSettings.heading_error_max, 0.2 rad)
JOIN_HEADING_ERROR = 0.2

Pose = tuple[float, float, float]  # m, m, rad: the front axle's
# What a control period starts from: pose, measured speed and steer angle, the speed and steer sent
# last, and the period dt [s].
MeasuredState = tuple[Pose, float, float, float, float, float]


def softmax_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """w_k = exp(-(S_k - min S)/lambda), normalised to sum 1 (§13.3). Float64."""
    shifted = np.asarray(costs, dtype=float) - np.min(costs)
    weights = np.exp(-shifted / temperature)
    return weights / weights.sum()


def savitzky_golay(sequence: np.ndarray, history: np.ndarray) -> np.ndarray:
    """The 9-tap quadratic Savitzky-Golay smoothing of each row of `sequence` (n, T).

    history (n, 4): the four values before the sequence, oldest first; the end is padded with the
    last value (as Nav2 does)."""
    tail = np.repeat(sequence[:, -1:], 4, axis=1)
    padded = np.concatenate([history, sequence, tail], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(padded, 9, axis=1)
    return windows @ SAVITZKY_GOLAY


class MPPIOutput(NamedTuple):
    steer_ref: float  # rad, within +-steer_angle_max
    speed_ref: float  # m/s, signed
    lateral_error: float  # m, e_y (left of the path heading positive), from the path projection
    heading_error: float  # rad, wrap(yaw - path heading)
    progress: float  # s/length, 0..1
    done: bool  # reached the end and stopped (latched until reset)
    curvature: float  # 1/m, at the foot point
    path_index: int  # nearest path sample
    segment: int  # direction segment (changes at cusps)
    effective_sample_size: float  # 1/sum(w^2), 1..K
    best_cost: float  # min_k S_k of the last iteration (critics + control cost)
    mean_cost: float  # mean_k S_k
    blocked: bool  # every rollout collided: the tracker commands a stop


class PathMPPITracker(TrackerCore[PathMPPISettings]):
    """MPPI path tracker (module docstring). Same step() signature and contract outputs as
    PathLQRTracker; lateral_error, heading_error, progress and done come from the same path projection
    (the tracker core's, controllers/tracker_core.py), and the held steer is the reference sent last.

    critics: the critic instances (default: default_critics(settings.weights)); adding a critic is
    adding a Critic subclass to CRITICS (and its weight to CriticWeights) or passing an instance here.
    """

    def __init__(self, settings: PathMPPISettings | None = None, plant: PlantParams | None = None,
                 critics: Sequence[Critic] | None = None) -> None:
        settings = settings or PathMPPISettings()
        super().__init__(settings, plant, settings.wheelbase)
        path = self.path
        self.model = ForkliftModel(self.wheelbase, self.steer_angle_max, settings)
        self.footprint = Footprint.of_truck(self.plant, self.wheelbase, settings.body_width,
                                            settings.body_rear_overhang, settings.footprint_sample_spacing)
        polygons, grids = parse_obstacles(settings.obstacles)
        self.costmap: Costmap | None = None
        if polygons or grids:
            margin = self.footprint.front + self.footprint.rear + settings.inflation_radius + 2.0
            bounds = (path.x.min() - margin, path.y.min() - margin, path.x.max() + margin, path.y.max() + margin)
            self.costmap = Costmap(polygons, grids, bounds, settings.costmap_resolution)
        self.segments = [SegmentGeometry(path, k, self.costmap, self.footprint, settings.speed_lookahead)
                         for k in range(path.segment_count)]
        self.critics = list(critics) if critics is not None else default_critics(settings.weights,
                                                                                  self.costmap is not None)
        self._std = np.array([[settings.speed_std], [settings.steer_rate_std]], dtype=FLOAT)
        self._gamma_over_variance = (settings.gamma / self._std.astype(float) ** 2).astype(FLOAT)
        self.optimal_trajectory: np.ndarray | None = None  # (T, 2) x, y [m] when publish_trajectory
        self.reset()

    # --- state -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._sequence: np.ndarray | None = None  # (2, T): speed [m/s], steer rate [rad/s]; None until the first step
        self._sent: list[list[float]] = []  # [age s, speed, steer rate, steer] of the controls sent, newest last
        self._rng = np.random.default_rng(self.settings.seed)
        self.optimal_trajectory = None

    def get_state(self) -> dict[str, Any]:
        """The mutable state as plain values and arrays (for FMU state save)."""
        return {**self.core_state(), "sequence": None if self._sequence is None else self._sequence.copy(),
                "sent": [list(entry) for entry in self._sent], "rng": self._rng.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        self.set_core_state(state)
        self._sequence = None if state["sequence"] is None else np.array(state["sequence"], dtype=float)
        self._sent = [list(entry) for entry in state["sent"]]
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = state["rng"]

    # --- one control period ----------------------------------------------------------------------------------
    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> MPPIOutput:
        """One control period: pose [m, rad] of the front axle, signed speed [m/s], measured steer
        angle [rad], payload [kg] and fork height [m] (the speed profile's tip-over limit; the
        kinematic rollout model does not depend on them), time since the last step dt [s] (the
        control is held that long; the warm start shifts by it)."""
        if not dt > 0.0:
            raise ParameterError("dt", dt, "a time step > 0 s")
        st = self.settings
        t = self.track(x, y, yaw, v, steer_angle, payload_mass, fork_height)
        if t.load_changed:
            for segment in self.segments:
                segment.refresh_speed(self.path)
        if t.done:
            return self.stopped(MPPIOutput, t)
        proj, last_steer = t.projection, t.held_steer
        last_speed = self._sent[-1][1] if self._sent else v
        if self._sequence is None:
            self._sequence = self.initial_sequence(proj)
        context = self._context(self.segments[proj.segment], (x, y, yaw), proj)
        history = self._history(v)
        state = ((x, y, yaw), v, steer_angle, last_speed, last_steer, dt)
        for _ in range(st.iteration_count):
            costs, weights = self._iterate(self._sequence, context, state, history)
        # The control cost is tiny next to collision_cost, and may be negative.
        blocked = self.costmap is not None and costs.min() >= 0.5 * st.collision_cost
        if blocked:  # stop where the truck is, steer held; start afresh from rest
            self._sequence = np.zeros((2, st.time_steps))
        speed_ref, steer_rate = (float(u) for u in self._sequence[:, 0])
        steer_ref = last_steer + steer_rate * dt  # within the stops: _constrain saw to it
        if abs(t.e_theta) > JOIN_HEADING_ERROR:
            # The kinematic rollouts know no tyre grip: joining, the sequence keeps to the join speed
            # (issue 25: loaded, forks high, it joined at 1.6 m/s, the steer tyre saturated, and hunted +-0.2 m).
            cap = self.path.join_speed_command(math.inf, v, steer_ref, self.wheelbase, st.steer_rate_max)
            speed_ref = math.copysign(min(abs(speed_ref), cap), speed_ref)
            np.clip(self._sequence[0], -cap, cap, out=self._sequence[0])
        if st.publish_trajectory:
            self.optimal_trajectory = self._optimal_trajectory(self._sequence, state, proj.direction)
        self._send(speed_ref, steer_rate, steer_ref, dt)
        self._sequence = self._shifted(self._sequence, dt)
        return MPPIOutput(steer_ref, speed_ref, t.e_y, t.e_theta, t.progress, False, proj.curvature, proj.index,
                          proj.segment, float(1.0 / np.sum(weights**2)), float(costs.min()), float(costs.mean()),
                          blocked)

    def initial_sequence(self, proj: Projection) -> np.ndarray:
        """The first step's warm start (2, T): the path's profile speed driven from the foot point
        (signed), steer rate 0. From rest that is the acceleration envelope, not a zero-speed
        sequence the samples would have to drag up to speed."""
        st = self.settings
        speeds: list[float] = []
        self.segments[proj.segment].profile_schedule(proj.s, st.time_steps, st.model_dt, speeds)
        return np.array([[proj.direction * speed for speed in speeds], [0.0] * st.time_steps])

    def _context(self, segment: SegmentGeometry, pose: Pose, proj: Projection) -> CriticContext:
        st = self.settings
        stride = st.trajectory_point_step
        schedule = segment.profile_schedule(proj.s, st.time_steps, st.model_dt)[(st.time_steps - 1) % stride::stride]
        target = segment.first_free_from(float(schedule[-1]))
        schedule[-1] = target
        schedule_x, schedule_y, index = segment.point(schedule)
        free = segment.free[index]
        free[-1] = True
        blocked = self.costmap is not None and PathAlignCritic.blocked_ahead(segment, proj.s, target)
        return CriticContext(segment, pose, proj.s, proj.distance_to_stop, target,
                             (float(schedule_x[-1]), float(schedule_y[-1])), schedule_x, schedule_y, free,
                             blocked, stride, st, self.costmap, self.footprint)

    def _iterate(self, sequence: np.ndarray, context: CriticContext, state: MeasuredState,
                 history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPPI iteration on `sequence` (self._sequence), which it replaces: noise, bound, roll out, cost,
        softmax, average, smooth."""
        st = self.settings
        pose, v, steer_angle, last_speed, last_steer, dt = state
        nominal = sequence.T[:, :, None].astype(FLOAT)  # (T, 2, 1)
        controls = self._rng.standard_normal((st.time_steps, 2, st.batch_size), dtype=FLOAT)
        controls *= self._std
        controls += nominal
        references = self.model.bound(controls, last_speed, last_steer, dt)
        rollouts = self.model.rollout(pose, v, steer_angle, controls, references, context.direction)
        costs = np.zeros(st.batch_size)
        for critic in self.critics:
            costs += critic.cost(rollouts, context)
        # §13.5: (gamma/sigma^2) sum_t eps_t u_t per axis, eps the bounded noise.
        control_cost = ((controls - nominal) * nominal).sum(axis=0)
        costs += (self._gamma_over_variance * control_cost).sum(axis=0)
        weights = softmax_weights(costs, st.temperature)
        averaged = (controls @ weights.astype(FLOAT)).T.astype(float)
        self._sequence = self._constrain(savitzky_golay(averaged, history), last_speed, last_steer, dt)
        return costs, weights

    def _constrain(self, sequence: np.ndarray, last_speed: float, last_steer: float, dt: float) -> np.ndarray:
        """Nav2's applyControlSequenceConstraints on a (2, T) sequence: speed within [speed_min,
        speed_max], then the sample bounds (rates, steer stops)."""
        st = self.settings
        controls = sequence.T[:, :, None].astype(FLOAT)
        np.clip(controls[:, 0], st.speed_min, st.speed_max, out=controls[:, 0])
        self.model.bound(controls, last_speed, last_steer, dt)
        return controls[:, :, 0].T.astype(float)

    def _history(self, v: float) -> np.ndarray:
        """(2, 4): the (speed, steer rate) in force 4, 3, 2, 1 model steps ago ((v, 0) before the first)."""
        dt = self.settings.model_dt
        history = np.empty((2, SAVITZKY_GOLAY_HISTORY))
        for column, steps_ago in enumerate(range(SAVITZKY_GOLAY_HISTORY, 0, -1)):
            age = steps_ago * dt - 1e-9
            # The newest control sent at least `age` ago was in force then.
            entry = next((e for e in reversed(self._sent) if e[0] >= age), None)
            history[:, column] = (v, 0.0) if entry is None else entry[1:3]
        return history

    def _send(self, speed: float, steer_rate: float, steer: float, dt: float) -> None:
        """Record a sent control (the held steer is its steer); ages count from when each was sent, as of
        the next step."""
        self._held_steer = steer
        for entry in self._sent:
            entry[0] += dt
        self._sent.append([dt, speed, steer_rate, steer])
        horizon = SAVITZKY_GOLAY_HISTORY * self.settings.model_dt
        while len(self._sent) > 1 and self._sent[1][0] >= horizon:
            self._sent.pop(0)

    def _shifted(self, sequence: np.ndarray, dt: float) -> np.ndarray:
        """The warm start advanced by dt: u(t) <- u(t + dt/model_dt steps), the last value held."""
        steps = self.settings.time_steps
        grid = np.arange(steps, dtype=float)
        shifted = np.minimum(grid + dt / self.settings.model_dt, steps - 1)
        return np.stack([np.interp(shifted, grid, row) for row in sequence])

    def _optimal_trajectory(self, sequence: np.ndarray, state: MeasuredState, direction: int) -> np.ndarray:
        """(T, 2) front-axle positions of the optimal `sequence` rolled out from the measured state."""
        pose, v, steer_angle, last_speed, last_steer, dt = state
        controls = sequence.T[:, :, None].astype(FLOAT)
        references = self.model.bound(controls, last_speed, last_steer, dt)
        rollout = self.model.rollout(pose, v, steer_angle, controls, references, direction)
        return np.column_stack([rollout.x[:, 0], rollout.y[:, 0]]).astype(float)
