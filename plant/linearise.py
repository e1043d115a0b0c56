"""Linear design models of the path-tracking error, for LQR design (article §9, §10, §11).

numpy/scipy only. Sign conventions (shared with controllers/path.py):

- the pose is the centre of the FRONT axle; yaw is counter-clockwise positive;
- the truck steers its REAR wheel: yaw_rate = -v*tan(delta)/L (article §10.1), so the steering
  entry of B is -v/L where front-steer textbooks (and PythonRobotics) have +v/L;
- e_y is the front-axle point's lateral offset from the path, positive to the LEFT of the path
  heading; e_theta = yaw - path_heading. The article (§9.1) writes "left negative, right
  positive", but its own A = [[0, v], [0, 0]] (§9.2, §14.1) only holds with left-positive e_y;
  we keep the matrix and state the sign;
- v is signed (v < 0 in reverse). The path heading is the truck BODY heading expected there,
  so e_theta stays small in reverse and the same matrices hold for both directions.

Error kinematics (derived in controllers/path_lqr.py's docstring, checked numerically in
tests/unit/test_path_lqr.py): de_y/dt = v*sin(e_theta), de_theta/dt = -v*tan(delta)/L - kappa*ds/dt.
The curvature term is a known input that the feedforward cancels, so the design models drop it.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .params import GRAVITY, ParameterError, PlantParams


def _check_speed(v: float) -> None:
    if not (np.isfinite(v) and v != 0.0):
        raise ParameterError("v", v, "a finite, non-zero speed (B's steering column vanishes at v = 0)")


def _append_steer_lag(A: np.ndarray, B: np.ndarray, steer_time_constant: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Append the closed steer loop as a state: d(delta)/dt = (delta_ref - delta)/tau; the input becomes delta_ref."""
    if steer_time_constant is None or steer_time_constant == 0.0:
        return A, B
    if not (np.isfinite(steer_time_constant) and steer_time_constant > 0.0):
        raise ParameterError("steer_time_constant", steer_time_constant, "None, 0 or a finite value > 0 s")
    n = A.shape[0]
    A_lag = np.zeros((n + 1, n + 1))
    A_lag[:n, :n] = A
    A_lag[:n, n] = B[:, 0]
    A_lag[n, n] = -1.0 / steer_time_constant
    B_lag = np.zeros((n + 1, 1))
    B_lag[n, 0] = 1.0 / steer_time_constant
    return A_lag, B_lag


def kinematic_error_model(v: float, wheelbase: float, steer_time_constant: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the rear-steer kinematic error model linearised at speed v [m/s].

    States [e_y (m), e_theta (rad)], input delta (rad); with a steer time constant tau [s] the
    states are [e_y, e_theta, delta - delta_ff] and the input is the steer reference.
    """
    _check_speed(v)
    if not (np.isfinite(wheelbase) and wheelbase > 0.0):
        raise ParameterError("wheelbase", wheelbase, "a finite value > 0 m")
    A = np.array([[0.0, v], [0.0, 0.0]])
    B = np.array([[0.0], [-v / wheelbase]])
    return _append_steer_lag(A, B, steer_time_constant)


def cornering_stiffness(params: PlantParams, payload_mass: float, fork_height: float = 0.0,
                        accel: float = 0.0) -> tuple[float, float]:
    """(front axle, steer tyre) cornering stiffness [N/rad] of the plant's brush tyres at small slip:
    coefficient * axle load, with the longitudinal load transfer of a forward accel [m/s^2]."""
    return params.cornering_stiffness(payload_mass, fork_height, accel)


def understeer_gradient(params: PlantParams, payload_mass: float, fork_height: float = 0.0) -> float:
    """Understeer gradient K [rad/(m/s^2)] of the rear-steer single-track truck at constant speed.

    Steady circle of curvature kappa at speed v (a_y = v^2 kappa, signed like kappa): the axle
    forces balance m a_y and the yaw moment, F_f = m a_y b/L, F_r = m a_y a/L (a = cg_x behind the
    front axle, b = L - a). The front axle slides outwards by F_f/C_f; the rear wheel, steered
    outwards, needs its velocity to point further out than itself by F_r/C_r. So
        delta = -(L kappa + K a_y),    K = (m/L) (b/C_f - a/C_r)
    (K > 0: understeer, more steer than the geometric -L kappa; note that for a rear-steer truck
    the steered tyre's slip REDUCES the steer needed). With stiffness proportional to axle
    load (C = k N, N_f = m g b/L, N_r = m g a/L) this is (1/g)(1/k_f - 1/k_r): the payload
    and fork height cancel in the linear range; payload acts through tyre saturation (mu N_r
    falls as the load unloads the steer wheel) and the yaw inertia. fork_height enters through
    the stiffness at zero acceleration only (none), kept for a consistent signature.
    """
    if not (np.isfinite(payload_mass) and payload_mass >= 0.0):
        raise ParameterError("payload_mass", payload_mass, "a finite value >= 0 kg")
    c_f, c_r = params.cornering_stiffness(payload_mass, fork_height)
    a = params.cg_x(payload_mass)
    b = params.wheelbase - a
    return params.mass_total(payload_mass) / params.wheelbase * (b / c_f - a / c_r)


def tip_lateral_accel(params: PlantParams, payload_mass: float, fork_height: float,
                      accel: float = 0.0) -> float:
    """Lateral acceleration [m/s^2] at which the plant's load_transfer_ratio reaches 1 on flat ground.

    Tipping over the diagonal edge of the stability triangle (front wheel to steer wheel, yawed by
    phi = atan(track/2 / L) from the truck's axis), at the CoG distance d from it and height h:
        h (a_y cos phi + accel sin phi) = g d   ->   a_y = (g d / h - accel sin phi) / cos phi.
    accel [m/s^2] is the forward acceleration (> 0 speeding up forwards moves the CoG's inertial
    load towards the steer wheel and the diagonal edge; braking relieves it but loads the front edge).
    """
    half_track = 0.5 * params.track_front
    edge = float(np.hypot(params.wheelbase, half_track))
    d = half_track * (params.wheelbase - params.cg_x(payload_mass)) / edge
    h = params.cg_height(payload_mass, fork_height)
    return (GRAVITY * d / h - accel * half_track / edge) / (params.wheelbase / edge)


def tip_braking_decel(params: PlantParams, payload_mass: float, fork_height: float) -> float:
    """Deceleration [m/s^2] of forward travel (or acceleration in reverse) at which the plant's
    load_transfer_ratio reaches 1 on the front axle's edge, on flat ground: the inertial load ahead,
    h a = g cg_x, tips the truck forward about its front wheels (a raised load braking)."""
    return GRAVITY * params.cg_x(payload_mass) / params.cg_height(payload_mass, fork_height)


def steer_grip_lateral_accel(params: PlantParams, payload_mass: float, fork_height: float,
                             accel: float = 0.0) -> float:
    """Lateral acceleration [m/s^2] of a steady turn at which the steer wheel's tyre saturates: it carries
    m a_y cg_x / L (moments about the front axle) against mu N_r, N_r its load with the longitudinal
    transfer of a forward accel [m/s^2] (braking, accel < 0, moves load off it: yaw authority lost)."""
    steer_load = params.axle_loads(payload_mass, fork_height, accel)[1]
    return (params.friction_coefficient * steer_load * params.wheelbase
            / (params.mass_total(payload_mass) * params.cg_x(payload_mass)))


def dynamic_error_model(v: float, params: PlantParams, payload_mass: float,
                        steer_time_constant: float | None = None, fork_height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the single-track (bicycle) lateral error model, rear steer, at speed v [m/s].

    States [e_y (m), de_y/dt (m/s), e_theta (rad), de_theta/dt (rad/s)] (+ delta - delta_ff with a
    steer lag), input delta (rad). Mass, yaw inertia and CoG position come from params at the
    given payload [kg], and the cornering stiffnesses from the axle loads (cornering_stiffness()),
    so the gains change with the load (article §11).

    Derivation (linear tyres, small angles, constant v and kappa). CoG a = cg_x behind the front
    axle, b = L - a ahead of the steer axle; v_F = lateral velocity of the front-axle point,
    r = yaw rate. A tyre's lateral force opposes its lateral sliding, F = C*(v*delta_wheel - v_lat)/|v|,
    which holds in both directions of travel:
        F_f = -C_f*v_F/|v|,     F_r = C_r*(v*delta - v_F + L*r)/|v|
        m*(dv_F/dt - a*dr/dt + v*r) = F_f + F_r,     I_z*dr/dt = a*F_f - b*F_r.
    With de_y/dt = v*e_theta + v_F and de_theta/dt = r - r_path (r_path = kappa*ds/dt, the
    path's yaw rate, dropped here: the feedforward's job):
        d2e_y/dt2 = (F_f + F_r)/m + a*(a*F_f - b*F_r)/I_z,    d2e_theta/dt2 = (a*F_f - b*F_r)/I_z.
    As C_f, C_r -> infinity this tends to the kinematic model (tested).
    """
    _check_speed(v)
    if not (np.isfinite(payload_mass) and payload_mass >= 0.0):
        raise ParameterError("payload_mass", payload_mass, "a finite value >= 0 kg")
    L = params.wheelbase
    a = params.cg_x(payload_mass)
    b = L - a
    mass = params.mass_total(payload_mass)
    inertia = params.yaw_inertia(payload_mass)
    c_f, c_r = params.cornering_stiffness(payload_mass, fork_height)
    inv_speed = 1.0 / abs(v)
    # Tyre forces as rows over [e_y, de_y, e_theta, de_theta, delta] (v_F = de_y - v*e_theta, r = de_theta).
    front = inv_speed * np.array([0.0, -c_f, c_f * v, 0.0, 0.0])
    rear = inv_speed * np.array([0.0, -c_r, c_r * v, c_r * L, c_r * v])
    yaw_accel = (a * front - b * rear) / inertia
    lateral_accel = (front + rear) / mass + a * yaw_accel
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, :] = lateral_accel[:4]
    A[2, 3] = 1.0
    A[3, :] = yaw_accel[:4]
    B = np.array([[0.0], [lateral_accel[4]], [0.0], [yaw_accel[4]]])
    return _append_steer_lag(A, B, steer_time_constant)


def with_lateral_integral(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Append x_I with dx_I/dt = e_y (state 0) for LQI (article §8.2); x_I is the last state."""
    n = A.shape[0]
    A_aug = np.zeros((n + 1, n + 1))
    A_aug[:n, :n] = A
    A_aug[n, 0] = 1.0
    B_aug = np.vstack([B, np.zeros((1, B.shape[1]))])
    return A_aug, B_aug


def with_steer_command(Ad: np.ndarray, Bd: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The discrete model with the steer command as a state and its rate as the input (the steer axis in
    the design, article §7: the axis slews, so the tracker moves its command at a bounded rate).

    (Ad, Bd) take the steer command delta_c as their input, held over a period. The tracker keeps the
    command it sent last, delta_c[k], and sends delta_c[k+1] = delta_c[k] + T*w[k] at step k, which the
    axis then follows over [k, k+1] (zero computational delay, docs/architecture.md "Master semantics"):
        x[k+1] = Ad x[k] + Bd (delta_c[k] + T w[k]),    delta_c[k+1] = delta_c[k] + T w[k].
    States [x, delta_c], input w [rad/s]: exact for a command held between samples."""
    if not (np.isfinite(T) and T > 0.0):
        raise ParameterError("sample_time", T, "a finite value > 0 s")
    n = Ad.shape[0]
    b = np.asarray(Bd, dtype=float).reshape(n)
    A_aug = np.zeros((n + 1, n + 1))
    A_aug[:n, :n] = Ad
    A_aug[:n, n] = b
    A_aug[n, n] = 1.0
    B_aug = np.zeros((n + 1, 1))
    B_aug[:n, 0] = T * b
    B_aug[n, 0] = T
    return A_aug, B_aug


def with_steer_command_continuous(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The continuous counterpart of with_steer_command: d(delta_c)/dt = w, the plant driven by delta_c."""
    n = A.shape[0]
    A_aug = np.zeros((n + 1, n + 1))
    A_aug[:n, :n] = A
    A_aug[:n, n] = np.asarray(B, dtype=float).reshape(n)
    B_aug = np.zeros((n + 1, 1))
    B_aug[n, 0] = 1.0
    return A_aug, B_aug


def discretize(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over T [s]: expm of [[A, B], [0, 0]]*T = [[Ad, Bd], [0, I]]."""
    if not (np.isfinite(T) and T > 0.0):
        raise ParameterError("sample_time", T, "a finite value > 0 s")
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = expm(block * T)
    return phi[:n, :n], phi[:n, n:]


def rear_axle_lateral_tf(v: float, wheelbase: float) -> tuple[np.ndarray, np.ndarray]:
    """Transfer function delta -> lateral position of the steer (rear) axle, straight-line linearisation.

    Y_R(s)/Delta(s) = v*(L*s - v)/(L*s^2) (article §10.2): a zero at s = v/L, in the right half
    plane when driving forward (non-minimum phase), in the left half plane in reverse (§10.3).
    Returns (num, den) as polynomial coefficients in descending powers of s, den monic.
    """
    _check_speed(v)
    return np.array([v, -v * v / wheelbase]), np.array([1.0, 0.0, 0.0])
