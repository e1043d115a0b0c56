"""Path tracking by gain-scheduled LQR with curvature feedforward and optional LQI (article §8.2, §9, §10, §11).

The PathLQR FMU wraps PathLQRTracker unchanged. Sign conventions (as controllers/path.py):

- pose = centre of the FRONT axle, yaw CCW positive; the truck steers its REAR wheel, so
  yaw_rate = -v*tan(delta)/L and the steering entry of B is -v/L (PythonRobotics: +v/L);
- e_y > 0 when the front axle is LEFT of the path heading (the article's §9.1 says "left
  negative", but its A = [[0, v], [0, 0]] needs left-positive e_y); e_theta = wrap(yaw - heading);
- v < 0 in reverse; the path heading is the BODY heading expected there (travel tangent + pi on
  reverse segments), s increases along the path, kappa = d(heading)/ds; sigma = +/-1 is the
  segment's direction.

Error dynamics (derived here; the article's §9.1 formula was stripped). Write the front axle as
p = p_path(s) + e_y*n, with t = (cos h, sin h) the path heading, n its left normal, so that
dp_path/ds = sigma*t and dn/ds = -kappa*t. Then v*(cos yaw, sin yaw) = ds/dt*(sigma - kappa*e_y)*t + de_y/dt*n:
    de_y/dt     = v*sin(e_theta)
    ds/dt       = sigma*v*cos(e_theta)/(1 - sigma*kappa*e_y)
    de_theta/dt = -v*tan(delta)/L - kappa*ds/dt   (= -v*tan(delta)/L - kappa*|v| near the path)
so the same A and B hold in both directions. The curvature term vanishes for
tan(delta) = -sigma*L*kappa whatever the sign of v: the feedforward is delta_ff = -atan(sigma*L*kappa),
i.e. -atan(L*kappa) forward and +atan(L*kappa) in reverse (the article's +atan(L*kappa), §9.3, is front steer).

With slip (model "dynamic"): the tyres need slip angles to carry the turn, so the steady turn of the
single-track model (steady_cornering) adds the payload-dependent understeer term -K_us*v^2*kappa to
the feedforward, and its front-axle slip angle becomes the heading reference (the body crabs by it
on a curve; fed back as an error it would hold e_y off the path). The rates de_y/dt = v*sin(e_theta)
+ v_F*cos(e_theta) and de_theta/dt = r - kappa*ds/dt take v_F and r from steady_slip: an estimate
from v, the steer angle and the payload, since trucks do not measure their lateral velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np
from scipy.linalg import solve_continuous_are

from forklift_cosim.plant.linearise import (discretize, dynamic_error_model, kinematic_error_model,
                                            with_lateral_integral, with_steer_command,
                                            with_steer_command_continuous)
from forklift_cosim.plant.params import ParameterError, PlantParams

from .lqr import GainSchedule, bryson
from .path import Path, SpeedProfileSettings, shared_setting
from .steer_axis import STEER_AXIS
from .tracker_core import TrackerCore, TrackerOutput, Tracking, clamp
from .tracker_settings import check_finite, check_positive_or_none, setting

ErrorModel = tuple[np.ndarray, np.ndarray]  # continuous (A, B) of an error model

DESIGN_MODELS = ("kinematic", "dynamic")
# Which gain the tracker uses. "scheduled": K(v, m) from the schedule (signed speed, measured
# payload). The other two exist to reproduce the article's warnings: "fixed_forward" uses the
# forward gain K(|v|, m) in reverse too (§10.3), "fixed_payload" ignores the measured payload and
# schedules at fixed_payload_mass (one gain for every load, §11.2), "continuous" schedules gains
# solved from the continuous-time Riccati equation (CARE) and runs them in the sampled loop (§5.4).
GAIN_DESIGNS = ("scheduled", "fixed_forward", "fixed_payload", "continuous")


@dataclass
class PathLQRSettings:
    """Parameters of the path-tracking LQR. Q and R come from Bryson's rule (§4.3): each *_max is the
    allowance of one state or input; math.inf leaves a state unpenalised. SI units.

    The steer axis is in the design (controllers/steer_axis.py, article §7): its lag
    (steer_time_constant) and the command's deviation from the feedforward are states, the rate of
    that deviation is the input, bounded by the axis' slew (steer_rate_max); the feedforward passes
    straight to the command. The allowances (the rationale of each default; figures for the
    kinematic design, empty, docs/trackers.md):
    - steer_rate_max: the input's allowance is the slew the axis has, so the LQR moves the command as
      fast as the axis can follow and no faster: a rate it cannot follow only builds a lag the loop
      did not plan for (with the old angle-command design, the bang-bang limit cycle of issue 25).
      This weight sets the loop's speed: 1/K_c = 0.145 s at 1.2 m/s, about the axis' own lag;
    - lateral_error_max 0.3 m: the static e_y gain K_y/(K_delta + K_c) is then 4.1 rad/m at
      1.2 m/s (8.4 at 0.6, 2.4 at 2.0 m/s), so e_y alone asks for full lock only 0.29 m off the path
      at 1.2 m/s, an error the axis corrects at its slew within the approach (lock in 0.4 s); past
      that steer_share_max and the approach-angle clamp take over. The allowance equals the error at
      which its own term reaches full lock at the shipped paths' middle cruise (1.2 m/s). The gains
      barely depend on it (0.1 m gives 4.7 rad/m, 0.05 m 5.8): the rate weight dominates;
    - heading_error_max 0.2 rad and the command allowance steer_max (full lock): a truck joining at
      the approach angle is not charged for the steer that turns it back.
    """

    path: str = shared_setting("path")
    model: str = setting("dynamic", "", "design model: kinematic [e_y, e_theta] or dynamic single-track "
                         "[e_y, de_y, e_theta, de_theta] (slip rates and understeer feedforward)",
                         choices=DESIGN_MODELS)
    lateral_error_max: float = setting(0.3, "m", "Bryson allowance of e_y (Q = 1/max^2)", min=0.0)  # §4.3
    heading_error_max: float = setting(0.2, "rad", "Bryson allowance of e_theta", min=0.0)  # §14.1
    lateral_rate_max: float = math.inf  # m/s, dynamic model only
    heading_rate_max: float = math.inf  # rad/s, dynamic model only
    steer_deviation_max: float = math.inf  # rad, on delta - delta_ff (the steer-lag state)
    integral_max: float = setting(0.1, "m.s", "Bryson allowance of the e_y integral", min=0.0)
    steer_max: float = setting(1.2, "rad", "Bryson allowance of the steer command's deviation from the "
                               "feedforward (a state)", min=0.0)
    steer_rate_max: float = setting(STEER_AXIS.rate_max, "rad/s", "slew limit of the steer command (the "
                                    "identified steer axis'), and the Bryson allowance of its rate (R)", min=0.0)
    use_integral: bool = setting(True, "", "LQI: integral of e_y in the state (§8.2)")
    integral_steer_limit: float = setting(0.2, "rad", "clamp of the integral's share of the steer command",
                                          min=0.0)
    approach_angle_max: float = setting(0.7, "rad", "a truck far off the path converges at about this "
                                        "heading error", min=0.0)
    # Cap of e_y's share of the static steer command (K_y/(K_delta + K_c) e_y), as a fraction of the
    # steer limit (None: no cap): far off the path, e_y alone never asks for more than 0.8 of full
    # lock, so the heading term keeps authority to end the turn-in before the truck crosses the path.
    steer_share_max: float | None = setting(0.8, "1", "cap of e_y's share of the steer command, fraction of "
                                            "the steer limit (0 = no cap)", min=0.0, max=1.0, none_is_zero=True)
    use_feedforward: bool = setting(True, "", "curvature feedforward delta_ff = -atan(L*kappa) (§9.3), with "
                                    "the understeer term K_us*v^2*kappa of the dynamic model")
    steer_time_constant: float = setting(STEER_AXIS.time_constant, "s", "lag of the closed steer loop in the "
                                         "design model, the identified steer axis' (0 = none)", min=0.0)
    sample_time: float = setting(0.02, "s", "sampling period the gains are designed for", min=0.0)
    speeds: tuple = (-2.0, -1.2, -0.6, -0.2, 0.2, 0.6, 1.2, 2.0, 3.0)  # m/s, signed schedule grid
    payloads: tuple = (0.0, 500.0, 1000.0, 1500.0)  # kg, schedule grid
    speed_floor: float = setting(0.2, "m/s", "below this speed the gain at the floor is used", min=0.0)
    wheelbase: float | None = setting(None, "m", "design wheelbase (0 = the default plant's)", min=0.0,
                                      none_is_zero=True)
    steer_angle_max: float | None = shared_setting("steer_angle_max")
    speed_profile: SpeedProfileSettings = shared_setting("speed_profile")
    goal_tolerance: float = shared_setting("goal_tolerance")
    gain_design: str = setting("scheduled", "", "scheduled, fixed_forward (forward gains in reverse, §10.3), "
                               "fixed_payload (§11.2) or continuous (CARE gains in the sampled loop, §5.4)",
                               choices=GAIN_DESIGNS)
    fixed_payload_mass: float = setting(0.0, "kg", "the payload every gain is taken at with gain_design "
                                        "fixed_payload", min=0.0)
    stop_speed: float = shared_setting("stop_speed")
    speed_lookahead: float = setting(0.3, "m", "where the acceleration envelope is read ahead (plus "
                                     "|v|*sample_time)", min=0.0)
    stop_time: float = shared_setting("stop_time")

    def validate(self) -> None:
        if self.model not in DESIGN_MODELS:
            raise ParameterError("model", self.model, f"one of {', '.join(DESIGN_MODELS)}")
        if self.gain_design not in GAIN_DESIGNS:
            raise ParameterError("gain_design", self.gain_design, f"one of {', '.join(GAIN_DESIGNS)}")
        if not (isinstance(self.fixed_payload_mass, (int, float)) and math.isfinite(self.fixed_payload_mass)
                and self.fixed_payload_mass >= 0.0):
            raise ParameterError("fixed_payload_mass", self.fixed_payload_mass, "a finite mass >= 0 kg")
        for name in ("lateral_error_max", "heading_error_max", "lateral_rate_max", "heading_rate_max",
                     "steer_deviation_max", "integral_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0.0) or math.isnan(value):
                raise ParameterError(name, value, "a value > 0 (math.inf for no penalty)")
        check_finite(self, ("steer_max", "steer_rate_max", "integral_steer_limit", "approach_angle_max", "sample_time", "speed_floor",
                            "goal_tolerance", "stop_speed", "stop_time"), positive=True)
        check_finite(self, ("steer_time_constant", "speed_lookahead"), positive=False)
        check_positive_or_none(self, ("wheelbase", "steer_angle_max"))
        if self.steer_share_max is not None and not (isinstance(self.steer_share_max, (int, float))
                                                     and 0.0 < self.steer_share_max <= 1.0):
            raise ParameterError("steer_share_max", self.steer_share_max, "None or a fraction in (0, 1]")
        self.speed_profile.validate()


def continuous_lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K = R^-1 B' P with P the CARE solution: the continuous-time LQR gain (§5.3), u = -K x."""
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


class ContinuousGainSchedule(GainSchedule):
    """The gain schedule's grid and interpolation, with each K solved from the CARE of the
    continuous model instead of the DARE: the design §5.4 warns against in a slowly sampled loop.
    The base class still solves and checks the discrete design; its gain tables are replaced.

    design(v, m) returns the discrete (Ad, Bd) as for GainSchedule, continuous_design(v, m) the
    continuous (A, B).
    """

    def __init__(self, speeds: Sequence[float], payloads: Sequence[float], design: Callable[[float, float], ErrorModel],
                 continuous_design: Callable[[float, float], ErrorModel], Q: np.ndarray, R: np.ndarray,
                 speed_floor: float = 0.2) -> None:
        super().__init__(speeds, payloads, design, Q, R, speed_floor)
        gains = np.array([[continuous_lqr_gain(*continuous_design(v, m), self.Q, self.R)[0] for m in self.payloads]
                          for v in self.speeds])
        n_reverse = len(self._reverse_speeds)
        self._reverse_gains = gains[:n_reverse].tolist()
        self._forward_gains = gains[n_reverse:].tolist()
        self.gains = gains


class SteadyTurn:
    """The steady turns of the linear single-track model (plant/linearise.py dynamic_error_model, the
    same tyres and loads the LQR is designed on) at one speed v [m/s] (signed) and payload [kg].

    Steady state: dr/dt = 0 and dv_F/dt = 0, i.e. the tyre forces give the CoG's centripetal
    acceleration v*r and no yaw moment. In the model's states (e_y, de_y, e_theta, de_theta) the tyre
    forces see v_F = de_y - v*e_theta and r = de_theta, so the steady state is x = (0, 0, theta, r)
    with theta = -v_F/v, the front axle's slip angle:
        A[1,2]*theta + A[1,3]*r + B[1]*delta = v*r,     A[3,2]*theta + A[3,3]*r + B[3]*delta = 0.
    At r = kappa*|v| this is the rear-steer understeer formula delta = -sigma*L*kappa - K_us*v^2*kappa,
    K_us = m/L*(b/C_f - a/C_r) (a: CoG behind the front axle, b = L - a) at the payload, whatever
    cornering stiffnesses dynamic_error_model uses (tests/unit/test_path_tracking_dynamic.py).
    """

    def __init__(self, v: float, plant: PlantParams, payload_mass: float):
        A, B = dynamic_error_model(v, plant, payload_mass)
        self.v = v
        (self._a12, self._a13, self._b1), (self._a32, self._a33, self._b3) = (
            (float(A[row, 2]), float(A[row, 3]), float(B[row, 0])) for row in (1, 3))

    def cornering(self, yaw_rate: float) -> tuple[float, float]:
        """(delta, theta) [rad] of the steady turn at yaw rate r [rad/s] (Cramer's rule on the 2x2)."""
        r1 = (self.v - self._a13) * yaw_rate
        r3 = -self._a33 * yaw_rate
        det = self._a12 * self._b3 - self._b1 * self._a32
        return (self._a12 * r3 - self._a32 * r1) / det, (r1 * self._b3 - self._b1 * r3) / det

    def slip(self, delta: float) -> tuple[float, float]:
        """(v_F [m/s], r [rad/s]) of the steady turn at steer angle delta [rad] (the inverse)."""
        m12 = self._a13 - self.v
        r1, r3 = -self._b1 * delta, -self._b3 * delta
        det = self._a12 * self._a33 - m12 * self._a32
        theta = (r1 * self._a33 - m12 * r3) / det
        return -self.v * theta, (self._a12 * r3 - self._a32 * r1) / det


def steady_cornering(v: float, plant: PlantParams, payload_mass: float, yaw_rate: float) -> tuple[float, float]:
    """(delta, theta): steer angle and front-axle slip angle [rad] of the steady turn at yaw rate r [rad/s]."""
    return SteadyTurn(v, plant, payload_mass).cornering(yaw_rate)


def steady_slip(v: float, plant: PlantParams, payload_mass: float, delta: float) -> tuple[float, float]:
    """(v_F [m/s], r [rad/s]): front-axle lateral velocity and yaw rate of the steady turn at steer delta."""
    return SteadyTurn(v, plant, payload_mass).slip(delta)


class PathLQRTracker(TrackerCore[PathLQRSettings]):
    """Gain-scheduled LQR path tracker: steer_ref = delta_ff - K(v, m) x, clamped; speed_ref from the path.

    The schedule variable is the measured signed speed v, except when |v| < speed_floor: then
    the truck is (nearly) stopped, the steering has no effect on the errors (B ~ v), and the
    gain only matters for what the truck does when it moves off, which is in the direction of
    the current segment. So the gain is taken at sigma*speed_floor, and at a cusp it switches
    to the reverse gain as soon as the projection moves onto the reverse segment, before the
    wheels turn. (Scheduling on |v| alone would keep the forward gain, which is unstable in
    reverse, §10.3; scheduling on the profile speed alone would ignore an overshoot.)

    path: a loaded path to steer on (PathMPC shares its own with its LQR special case); None loads it.
    """

    def __init__(self, settings: PathLQRSettings | None = None, plant: PlantParams | None = None,
                 path: Path | None = None) -> None:
        settings = settings or PathLQRSettings()
        super().__init__(settings, plant, settings.wheelbase, path)
        self._design_plant = replace(self.plant, wheelbase=self.wheelbase)
        self._lag = settings.steer_time_constant > 0.0
        self._dynamic = settings.model == "dynamic"

        allowances = [settings.lateral_error_max, settings.heading_error_max]
        if self._dynamic:
            allowances = [settings.lateral_error_max, settings.lateral_rate_max,
                          settings.heading_error_max, settings.heading_rate_max]
        if self._lag:
            allowances.append(settings.steer_deviation_max)
        if settings.use_integral:
            allowances.append(settings.integral_max)
        allowances.append(settings.steer_max)  # the command sent last
        Q, R = bryson(allowances), bryson([settings.steer_rate_max])
        if settings.gain_design == "continuous":
            self.schedule: GainSchedule = ContinuousGainSchedule(settings.speeds, settings.payloads, self.design_model,
                                                   self.continuous_design_model, Q, R, settings.speed_floor)
        else:
            self.schedule = GainSchedule(settings.speeds, settings.payloads, self.design_model, Q, R,
                                         settings.speed_floor)
        self.reset()

    def command_model(self, v: float, payload_mass: float) -> ErrorModel:
        """Continuous (A, B) of the error model driven by the steer command at speed v [m/s] and payload
        [kg]: the path errors, the axis lag's state, the LQI integral; the input is the command."""
        tau = self.settings.steer_time_constant or None
        if self._dynamic:
            A, B = dynamic_error_model(v, self._design_plant, payload_mass, tau)
        else:
            A, B = kinematic_error_model(v, self.wheelbase, tau)
        return with_lateral_integral(A, B) if self.settings.use_integral else (A, B)

    def continuous_design_model(self, v: float, payload_mass: float) -> ErrorModel:
        """Continuous (A, B) of the design model: command_model with the command as a state, its rate the input."""
        return with_steer_command_continuous(*self.command_model(v, payload_mass))

    def design_model(self, v: float, payload_mass: float) -> ErrorModel:
        """Discrete (Ad, Bd) of the design model at speed v [m/s] and payload [kg]: the command model held
        over a period, the command sent last a state, its rate the input (with_steer_command)."""
        T = self.settings.sample_time
        Ad, Bd = discretize(*self.command_model(v, payload_mass), T)
        return with_steer_command(Ad, Bd, T)

    def _gain_point(self, v: float, sigma: int, payload_mass: float) -> tuple[float, float]:
        """(speed, payload) the gain is scheduled at (gain_design)."""
        st = self.settings
        gain_speed = v if abs(v) >= st.speed_floor else sigma * st.speed_floor
        gain_payload = payload_mass
        if st.gain_design == "fixed_forward":
            gain_speed = abs(gain_speed)
        elif st.gain_design == "fixed_payload":
            gain_payload = st.fixed_payload_mass
        return gain_speed, gain_payload

    def reset(self) -> None:
        super().reset()
        self._integral = 0.0
        self._held_ff: float | None = None  # the feedforward the held steer held

    def get_state(self) -> dict[str, Any]:
        """The mutable state as plain values (for FMU state save)."""
        return {**self.core_state(), "integral": self._integral, "held_ff": self._held_ff}

    def set_state(self, state: dict[str, Any]) -> None:
        self.set_core_state(state)
        self._integral = float(state["integral"])
        self._held_ff = None if state["held_ff"] is None else float(state["held_ff"])

    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> TrackerOutput:
        """One control period: pose [m, rad] of the front axle, signed speed [m/s], measured steer
        angle [rad], payload [kg], time since the last step dt [s] (integrates the LQI state), fork
        height [m] (the speed profile's tip-over limit)."""
        st = self.settings
        t = self.track(x, y, yaw, v, steer_angle, payload_mass, fork_height)
        if t.crossed:
            # Past a cusp, a fresh integral: a lateral bias learnt driving one way does not carry
            # over to the other.
            self._integral = 0.0
        if t.done:
            return self.stopped(TrackerOutput, t, integral=self._integral)
        sigma, e_y = t.sigma, t.e_y
        steer_ff, theta_ref, turn = self._feedforward(v, t, payload_mass)
        K = self.schedule.gain_values(*self._gain_point(v, sigma, payload_mass))
        gain_speed = self._gain_point(v, sigma, payload_mass)[0]
        k_command = K[-1]
        approach_bound, e_y_bound, k_steer = self.e_y_bounds(K)
        feedback, k = self._state_feedback(K, t, v, steer_angle, payload_mass, clamp(e_y, e_y_bound),
                                           steer_ff, theta_ref, turn)
        if st.use_integral:
            k_integral = K[k]
            feedback += k_integral * self._integral
        # The command's deviation from the feedforward, as sent last; the feedforward itself passes
        # straight to the command (a change of path curvature is no feedback error to ramp out).
        command_deviation = t.held_steer - (steer_ff if self._held_ff is None else self._held_ff)
        feedback += k_command * command_deviation
        # The deviation moves at the rate the LQR asks, within the axis' slew; the command stops at the steer limit.
        rate = clamp(-feedback, st.steer_rate_max)
        steer = steer_ff + command_deviation + rate * dt
        steer_ref = clamp(steer, self.steer_limit(v))
        if st.use_integral and rate == -feedback and steer_ref == steer and abs(e_y) <= approach_bound:
            # Conditional integration (not while the steer saturates or e_y is clamped), and clamp
            # the integral's share of the steer command.
            bound = st.integral_steer_limit * abs(k_steer) / max(abs(k_integral), 1e-9)
            self._integral = clamp(self._integral + e_y * dt, bound)
        self._held_steer, self._held_ff = steer_ref, steer_ff

        speed_ref = self.path.speed_command(t.projection, st.speed_lookahead + abs(v) * st.sample_time, st.stop_time)
        if abs(t.e_theta) > st.heading_error_max:
            # Joining (heading beyond its allowance): no faster than the axis can swing the tail safely.
            speed_ref = self.path.join_speed_command(speed_ref, v, steer_ref, self.wheelbase, st.steer_rate_max)
        p = t.projection
        return TrackerOutput(steer_ref, speed_ref, e_y, t.e_theta, t.progress, False, p.curvature,
                             steer_ff, self._integral, p.index, p.segment, gain_speed)

    def _feedforward(self, v: float, t: Tracking, payload_mass: float) -> tuple[float, float, SteadyTurn | None]:
        """(steer_ff, theta_ref [rad], the steady turn used or None): the curvature feedforward read where
        the truck will be once the steer lag has caught up, and with the slip model (dynamic, |v| >=
        speed_floor) the heading reference of the steady turn, the front axle's slip angle."""
        st = self.settings
        if not st.use_feedforward:
            return 0.0, 0.0, None
        p = t.projection
        kappa_ahead = self.path.curvature_at(p.s + abs(v) * st.steer_time_constant, p.segment)
        steer_ff = self.feedforward(t.sigma, kappa_ahead)
        if not (self._dynamic and abs(v) >= st.speed_floor):
            return steer_ff, 0.0, None
        # Understeer: the steady turn of the single-track model at the path's yaw rate kappa*|v|; its
        # linear delta is -sigma*L*kappa plus the understeer term, added to the exact kinematic one.
        turn = SteadyTurn(v, self._design_plant, payload_mass)
        delta_linear, theta_ref = turn.cornering(kappa_ahead * abs(v))
        return steer_ff + (delta_linear + t.sigma * self.wheelbase * kappa_ahead), theta_ref, turn

    def e_y_bounds(self, K: list[float]) -> tuple[float, float, float]:
        """(approach_bound [m], e_y_bound [m], k_steer) of the gains K: a far-off truck would saturate the
        steer on e_y alone and circle, so e_y is clamped where its feedback balances the heading term at
        approach_angle_max (it converges at that angle), and to its share of the steer limit; k_steer is
        the gain of the steer states together (K_delta + K_c)."""
        st = self.settings
        k_steer = K[-1] + (K[-3 if st.use_integral else -2] if self._lag else 0.0)
        k_heading = K[2] if self._dynamic else K[1]
        approach_bound = st.approach_angle_max * abs(k_heading / K[0])
        e_y_bound = approach_bound
        if st.steer_share_max is not None:
            # the static steer of e_y (all steer states equal, no rate) is K_y e_y / (K_delta + K_c)
            e_y_bound = min(e_y_bound, st.steer_share_max * self.steer_angle_max * abs(k_steer / K[0]))
        return approach_bound, e_y_bound, k_steer

    def error_rates(self, t: Tracking, v: float, steer_angle: float, payload_mass: float,
                    turn: SteadyTurn | None = None) -> tuple[float, float]:
        """(de_y/dt [m/s], de_theta/dt [rad/s]) of the dynamic model, from an estimate: trucks measure v
        (drive encoder), the steer angle and the payload (lift pressure) but not the lateral velocity,
        so v_F and r are the steady response of the same single-track model to the measured steer
        (steady_slip; the tyres' own lag, tens of ms, is left out; turn: that model's steady turn at
        v, if made already). Below speed_floor the no-slip kinematics (v_F = 0, r = -v tan(delta)/L),
        where the linear model is singular."""
        L = self.wheelbase
        lateral_velocity, yaw_rate = 0.0, -v * math.tan(steer_angle) / L
        if abs(v) >= self.settings.speed_floor:
            turn = turn or SteadyTurn(v, self._design_plant, payload_mass)
            lateral_velocity, r_linear = turn.slip(steer_angle)
            yaw_rate += r_linear + v * steer_angle / L  # the linear slip correction on the exact kinematics
        e_theta = t.e_theta
        return (v * math.sin(e_theta) + lateral_velocity * math.cos(e_theta),
                yaw_rate - t.projection.curvature * t.sigma * v)

    def _state_feedback(self, K: list[float], t: Tracking, v: float, steer_angle: float, payload_mass: float,
                        e_y_feedback: float, steer_ff: float, theta_ref: float,
                        turn: SteadyTurn | None) -> tuple[float, int]:
        """(K x over the error states and the steer lag's, the index in K of the next state)."""
        if self._dynamic:
            e_theta = t.e_theta
            e_y_rate, e_theta_rate = self.error_rates(t, v, steer_angle, payload_mass, turn)
            feedback = (K[0] * e_y_feedback + K[1] * e_y_rate + K[2] * (e_theta - theta_ref)
                        + K[3] * e_theta_rate)
            k = 4
        else:
            feedback = K[0] * e_y_feedback + K[1] * t.e_theta
            k = 2
        if self._lag:
            feedback += K[k] * (steer_angle - steer_ff)
            k += 1
        return feedback, k
