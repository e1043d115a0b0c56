"""LQR design (article §5.4, §14.1), Bryson weights (§4.3), the gain schedule (§11.2) and the design models."""

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from forklift_cosim.controllers.lqr import GainSchedule, bryson, dare_residual, dlqr
from forklift_cosim.plant.linearise import (discretize, dynamic_error_model, kinematic_error_model,
                                            rear_axle_lateral_tf, with_lateral_integral)
from forklift_cosim.plant.params import ParameterError, PlantParams

# Article §14.1: L = 1.6 m, v = 1 m/s, T = 0.02 s, Q = diag(1/0.05^2, 1/0.2^2), R = 1/1.2^2.
L, V, T = 1.6, 1.0, 0.02
Q = np.diag([400.0, 25.0])
R = np.array([[1.0 / 1.2**2]])
A = np.array([[0.0, V], [0.0, 0.0]])
B_FRONT = np.array([[0.0], [V / L]])  # the article's front-steer B
B_REAR = np.array([[0.0], [-V / L]])  # ours: rear steer


def riccati_iteration(Ad, Bd, Q, R, tol=1e-13, max_iter=200_000):
    """The Riccati difference equation iterated to its fixed point: an independent DARE solution."""
    P = Q.copy()
    for _ in range(max_iter):
        gain = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        P_next = Q + Ad.T @ P @ (Ad - Bd @ gain)
        if np.abs(P_next - P).max() < tol * np.abs(P).max():
            return P_next
        P = P_next
    raise AssertionError("Riccati iteration did not converge")


def article_discretisation(B):
    """§14.1's closed form for A^2 = 0: Ad = I + AT, Bd = (T I + T^2 A/2) B."""
    return np.eye(2) + A * T, (T * np.eye(2) + T**2 / 2 * A) @ B


# --- discretisation -----------------------------------------------------------------------------------
def test_discretize_matches_the_article_closed_form_when_a_squared_is_zero():
    Ad, Bd = discretize(A, B_REAR, T)
    Ad_ref, Bd_ref = article_discretisation(B_REAR)
    np.testing.assert_allclose(Ad, Ad_ref, atol=1e-15)
    np.testing.assert_allclose(Bd, Bd_ref, atol=1e-15)


def test_discretize_matches_the_taylor_series_for_a_general_system():
    # Ad = sum (A T)^k / k!, Bd = sum A^k T^(k+1) / (k+1)! B: the ZOH by another road than the block expm
    # (which scipy.signal.cont2discrete also takes, at 1.3 s of CPU to import scipy.signal). 40 terms:
    # |A T| = 2.5 here, the 40th is below 3^40/40! ~ 1e-29, the largest ~3 (no cancellation to speak of).
    A_dyn, B_dyn = dynamic_error_model(1.2, PlantParams(), 800.0, steer_time_constant=0.15)
    Ad, Bd = discretize(A_dyn, B_dyn, T)
    assert np.linalg.norm(A_dyn * T, 2) < 3.0
    term, Ad_ref, integral = np.eye(5), np.eye(5), np.eye(5) * T
    for k in range(1, 41):
        term = term @ A_dyn * (T / k)
        Ad_ref, integral = Ad_ref + term, integral + term * (T / (k + 1))
    Bd_ref = integral @ B_dyn
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-10, atol=1e-12)


# --- dlqr against independent solutions ----------------------------------------------------------------
@pytest.mark.parametrize("B", [B_FRONT, B_REAR], ids=["front_steer", "rear_steer"])
def test_article_example_gain_matches_the_riccati_difference_equation(B):
    Ad, Bd = article_discretisation(B)
    K, P, eigs = dlqr(Ad, Bd, Q, R)
    P_iter = riccati_iteration(Ad, Bd, Q, R)
    K_iter = np.linalg.solve(R + Bd.T @ P_iter @ Bd, Bd.T @ P_iter @ Ad)
    np.testing.assert_allclose(P, P_iter, rtol=1e-8)
    np.testing.assert_allclose(K, K_iter, rtol=1e-8)
    assert np.abs(eigs).max() < 1.0


def test_rear_steer_gain_is_the_front_steer_gain_with_the_steering_sign_flipped():
    K_front, P_front, eig_front = dlqr(*article_discretisation(B_FRONT), Q, R)
    K_rear, P_rear, eig_rear = dlqr(*article_discretisation(B_REAR), Q, R)
    np.testing.assert_allclose(K_rear, -K_front, rtol=1e-12)
    np.testing.assert_allclose(P_rear, P_front, rtol=1e-12)
    np.testing.assert_allclose(np.sort_complex(eig_rear), np.sort_complex(eig_front), rtol=1e-12)
    # Measured values of the article's example (front steer): K = [22.459, 10.168].
    np.testing.assert_allclose(K_front[0], [22.459, 10.168], atol=1e-3)


def test_scalar_dare_closed_form():
    # x+ = x + b u, cost q x^2 + r u^2: p^2 b^2 - q b^2 p - q r = 0.
    b, q, r = 0.3, 2.0, 0.5
    p = (q + math.sqrt(q * q + 4.0 * q * r / b**2)) / 2.0
    K, P, eigs = dlqr([[1.0]], [[b]], [[q]], [[r]])
    assert P[0, 0] == pytest.approx(p, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * p / (r + b * b * p), rel=1e-12)
    assert eigs[0].real == pytest.approx(1.0 - b * K[0, 0], rel=1e-12)


def test_discrete_gain_tends_to_the_continuous_gain_as_the_period_shrinks():
    P_c = solve_continuous_are(A, B_REAR, Q, R)
    K_c = np.linalg.solve(R, B_REAR.T @ P_c)
    # Closed form for this double integrator: K1 = -sqrt(q1/r) = -24 (rear steer's sign).
    assert K_c[0, 0] == pytest.approx(-24.0, rel=1e-10)
    # The discrete cost is the integral's Riemann sum divided by T: the same minimiser as T -> 0.
    K_d, *_ = dlqr(*discretize(A, B_REAR, 1e-4), Q, R)
    np.testing.assert_allclose(K_d, K_c, rtol=2e-3)


def test_dropping_the_half_t_squared_term_of_bd_shifts_the_second_gain_by_about_two_percent():
    """Article §14.1 claims ~2 %. Measured: K[1] moves by +2.23 %, K[0] by -0.0017 %."""
    Ad, Bd = article_discretisation(B_REAR)
    K_exact, *_ = dlqr(Ad, Bd, Q, R)
    K_trunc, *_ = dlqr(Ad, B_REAR * T, Q, R)
    shift = (K_trunc - K_exact)[0] / K_exact[0]
    assert 0.020 < shift[1] < 0.025
    assert abs(shift[0]) < 1e-4


def test_dare_residual_is_zero_at_the_solution_and_not_elsewhere():
    Ad, Bd = article_discretisation(B_REAR)
    _, P, _ = dlqr(Ad, Bd, Q, R)
    assert dare_residual(Ad, Bd, Q, R, P) < 1e-12
    assert dare_residual(Ad, Bd, Q, R, 1.01 * P) > 1e-4


def test_dlqr_rejects_a_free_input():
    with pytest.raises(ParameterError, match="R"):
        dlqr(*article_discretisation(B_REAR), Q, [[0.0]])


def test_bryson_rule():
    np.testing.assert_allclose(bryson([0.05, 0.2, math.inf]), np.diag([400.0, 25.0, 0.0]))
    assert bryson([1.2])[0, 0] == pytest.approx(1.0 / 1.44)
    with pytest.raises(ParameterError, match=r"max_values\[1\]"):
        bryson([0.05, 0.0])


# --- gain schedule -------------------------------------------------------------------------------------
SPEEDS = (-2.0, -1.2, -0.6, -0.2, 0.2, 0.6, 1.2, 2.0, 3.0)
PAYLOADS = (0.0, 500.0, 1000.0, 1500.0)
PLANT = PlantParams()


def dynamic_design(v, m):
    return discretize(*dynamic_error_model(v, PLANT, m, steer_time_constant=0.15), T)


Q_DYNAMIC = bryson([0.05, math.inf, 0.2, math.inf, math.inf])


@pytest.fixture(scope="module")
def schedule():
    return GainSchedule(SPEEDS, PAYLOADS, dynamic_design, Q_DYNAMIC, R)


def test_dare_residual_is_about_zero_at_every_grid_point(schedule):
    assert schedule.residuals.shape == (len(SPEEDS), len(PAYLOADS))
    assert schedule.residuals.max() < 1e-9
    assert schedule.spectral_radii.max() < 1.0


def test_schedule_equals_the_grid_gains_at_grid_points_and_is_bilinear_between(schedule):
    for i, v in enumerate(SPEEDS):
        for j, m in enumerate(PAYLOADS):
            K, *_ = dlqr(*dynamic_design(v, m), Q_DYNAMIC, R)
            np.testing.assert_allclose(schedule.gain(v, m), K[0], rtol=1e-12)
    # Cell centre = mean of the four corners; a point 1/4 along v, 3/4 along m = bilinear weights.
    corners = schedule.gains[5:7, 1:3]  # v in (0.6, 1.2), m in (500, 1000)
    np.testing.assert_allclose(schedule.gain(0.9, 750.0), corners.mean(axis=(0, 1)), rtol=1e-12)
    expected = (0.75 * 0.25 * corners[0, 0] + 0.75 * 0.75 * corners[0, 1]
                + 0.25 * 0.25 * corners[1, 0] + 0.25 * 0.75 * corners[1, 1])
    np.testing.assert_allclose(schedule.gain(0.75, 875.0), expected, rtol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["forward", "reverse"])
def test_schedule_is_continuous_with_no_jump_at_grid_lines(schedule, sign):
    step = 0.001
    speeds = sign * np.arange(0.2, 3.0, step)
    for m in (0.0, 320.0, 1000.0, 1500.0):
        gains = np.array([schedule.gain(v, m) for v in speeds])
        jumps = np.abs(np.diff(gains, axis=0)).max(axis=0)
        # Bilinear: the steepest cell slope times the step bounds every difference; a jump at a
        # grid line would break it.
        grid = np.array(SPEEDS)
        side = grid * sign > 0
        grid_gains = np.array([schedule.gain(v, m) for v in grid[side]])
        slope = np.abs(np.diff(grid_gains, axis=0) / np.diff(grid[side])[:, None]).max(axis=0)
        assert np.all(jumps <= slope * step * 1.001 + 1e-12)
    payloads = np.arange(0.0, 1500.0, 1.0)
    gains = np.array([schedule.gain(sign * 1.0, m) for m in payloads])
    assert np.abs(np.diff(gains, axis=0)).max() < 0.01


def test_schedule_gain_depends_on_payload_with_the_dynamic_model(schedule):
    empty, loaded = schedule.gain(2.0, 0.0), schedule.gain(2.0, 1500.0)
    assert np.abs(loaded - empty).max() > 0.05 * np.abs(empty).max()


def test_speed_floor_holds_the_gain_at_plus_minus_floor_and_never_blends_across_zero(schedule):
    np.testing.assert_array_equal(schedule.gain(0.05, 500.0), schedule.gain(0.2, 500.0))
    np.testing.assert_array_equal(schedule.gain(0.0, 500.0), schedule.gain(0.2, 500.0))
    np.testing.assert_array_equal(schedule.gain(-0.05, 500.0), schedule.gain(-0.2, 500.0))
    # The e_theta gain changes sign with the direction of travel (B ~ -v/L).
    assert schedule.gain(0.2, 500.0)[2] * schedule.gain(-0.2, 500.0)[2] < 0.0
    # Outside the grid the edge gains hold.
    np.testing.assert_array_equal(schedule.gain(5.0, 3000.0), schedule.gain(3.0, 1500.0))


def test_schedule_grid_validation():
    with pytest.raises(ParameterError, match="speeds"):
        GainSchedule((-0.6, 0.1, 0.6), PAYLOADS, dynamic_design, Q_DYNAMIC, R)
    with pytest.raises(ParameterError, match="speeds"):
        GainSchedule((0.2, 0.6), PAYLOADS, dynamic_design, Q_DYNAMIC, R)
    with pytest.raises(ParameterError, match="payloads"):
        GainSchedule(SPEEDS, (500.0, 0.0), dynamic_design, Q_DYNAMIC, R)


def test_unstabilisable_grid_point_raises_naming_it():
    def design(v, m):
        if v == 1.2 and m == 1000.0:  # an unstable mode the input cannot reach
            return np.array([[1.05, 0.0], [0.0, 1.0]]), np.array([[0.0], [T]])
        return discretize(*kinematic_error_model(v, L), T)

    with pytest.raises(ParameterError) as info:
        GainSchedule(SPEEDS, PAYLOADS, design, Q, R)
    message = str(info.value)
    assert "v=1.2 m/s" in message and "m=1000 kg" in message
    assert "spectral radius 1.05" in message


# --- design models ---------------------------------------------------------------------------------------
def test_kinematic_model_signs_and_steer_lag():
    A_k, B_k = kinematic_error_model(-0.8, L)
    np.testing.assert_array_equal(A_k, [[0.0, -0.8], [0.0, 0.0]])
    np.testing.assert_allclose(B_k, [[0.0], [0.8 / L]])
    A_lag, B_lag = kinematic_error_model(1.0, L, steer_time_constant=0.15)
    np.testing.assert_allclose(A_lag, [[0, 1, 0], [0, 0, -1 / L], [0, 0, -1 / 0.15]])
    np.testing.assert_allclose(B_lag[:, 0], [0, 0, 1 / 0.15])
    A_i, B_i = with_lateral_integral(A_lag, B_lag)
    np.testing.assert_array_equal(A_i[3], [1.0, 0.0, 0.0, 0.0])
    assert B_i.shape == (4, 1) and B_i[3, 0] == 0.0
    with pytest.raises(ParameterError, match="'v'"):
        kinematic_error_model(0.0, L)


def frequency_response(A, B, output, omega):
    n = A.shape[0]
    return (np.linalg.solve(1j * omega * np.eye(n) - A, B)[output, 0])


@pytest.mark.parametrize("v", [1.0, -0.8])
def test_dynamic_model_tends_to_the_kinematic_model_with_stiff_tyres(v):
    stiff = PlantParams(cornering_coefficient_front=1e4, cornering_coefficient_rear=7e3)
    A_d, B_d = dynamic_error_model(v, stiff, 700.0)
    A_k, B_k = kinematic_error_model(v, stiff.wheelbase)
    for omega in (0.3, 1.0, 3.0):
        kin = frequency_response(A_k, B_k, 0, omega)  # -v^2/(L s^2): the front axle is a double integrator
        assert kin == pytest.approx(v * v / (stiff.wheelbase * omega**2), rel=1e-12)
        assert frequency_response(A_d, B_d, 0, omega) == pytest.approx(kin, rel=1e-3)
        assert frequency_response(A_d, B_d, 2, omega) == pytest.approx(frequency_response(A_k, B_k, 1, omega),
                                                                        rel=1e-3)
    # With the default tyres the tyre lag shows at 1 rad/s: 5-7 % (measured).
    A_n, B_n = dynamic_error_model(v, PlantParams(), 700.0)
    ratio = frequency_response(A_n, B_n, 0, 1.0) / frequency_response(A_k, B_k, 0, 1.0)
    assert 1e-3 < abs(ratio - 1.0) < 0.15


def test_dynamic_model_steady_yaw_rate_has_the_rear_steer_understeer_gradient():
    """Steady turn of the single-track model: r/delta = -(v/L)/(1 - v^2 m (a/C_r - b/C_f)/L^2)."""
    plant = PlantParams()
    v, payload = 2.0, 1500.0
    A_d, B_d = dynamic_error_model(v, plant, payload)
    a = plant.cg_x(payload)
    b = plant.wheelbase - a
    mass = plant.mass_total(payload)
    c_f, c_r = plant.cornering_stiffness(payload)
    expected = -(v / plant.wheelbase) / (1.0 - v * v * mass * (a / c_r - b / c_f) / plant.wheelbase**2)
    # Steady turn off a straight path, at the instant e_theta = 0: de_y = v_F and de_theta = r are
    # constant, so d2e_theta/dt2 = 0 and d2e_y/dt2 = v*r (the heading error grows at r).
    rows = A_d[[1, 3]][:, [1, 3]] - np.array([[0.0, v], [0.0, 0.0]])
    lateral_velocity, yaw_rate = np.linalg.solve(rows, -B_d[[1, 3], 0])
    assert yaw_rate == pytest.approx(expected, rel=1e-9)
    # Load-proportional tyres (C = k N) with the softer steer tyre: slight oversteer at any payload.
    assert abs(expected) > v / plant.wheelbase


def test_rear_axle_transfer_function_zero_and_wrong_way_start():
    for v in (1.0, -1.0):
        num, den = rear_axle_lateral_tf(v, L)
        np.testing.assert_allclose(np.roots(num), [v / L])
        np.testing.assert_array_equal(den, [1.0, 0.0, 0.0])
    # Step in delta: y_R(t) = delta*(v t - v^2 t^2/(2L)). Compare with the nonlinear kinematics.
    v, delta, dt = 1.0, 0.01, 1e-4
    x = y = yaw = 0.0
    samples = []
    for k in range(1, 50001):
        x += dt * v * math.cos(yaw)
        y += dt * v * math.sin(yaw)
        yaw += dt * (-v * math.tan(delta) / L)
        if k % 5000 == 0:
            t = k * dt
            samples.append((t, y - L * math.sin(yaw)))
    for t, y_rear in samples:
        assert y_rear == pytest.approx(delta * (v * t - v * v * t * t / (2 * L)), rel=1e-3, abs=1e-7)
    # Non-minimum phase: the rear axle first moves left (+) for a left steer, then right.
    assert samples[0][1] > 0.0 and samples[-1][1] < 0.0
