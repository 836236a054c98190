"""Velocity and acceleration estimators (DESIGN §12): against a NumPy transcription of each
form, and against the exact derivatives of known signals."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.sim import estimators
from fivebar_smc.toolbox.sim.hardware import Sensors

T = 1e-3


def run_casadi(sensors: Sensors, y: np.ndarray, theta0, dtheta0) -> tuple[np.ndarray, np.ndarray]:
    """The toolbox's estimator over the samples ``y`` (rows: samples, columns: joints)."""
    n = y.shape[1]
    ys, w = ca.SX.sym("y", n), ca.SX.sym("w", estimators.state_size(sensors, n))
    settings = estimators.parameter_values(sensors, T)
    v, a, nxt = estimators.estimate(sensors, ys, w, T, ca.DM(settings))
    f = ca.Function("est", [ys, w], [v, a, nxt])
    state = estimators.initial_state(sensors, theta0, dtheta0, T)
    vs, as_ = [], []
    for row in y:
        v, a, state = (np.asarray(o).ravel() for o in f(row, state))
        vs.append(v)
        as_.append(a)
    return np.array(vs), np.array(as_)


def run_numpy(sensors: Sensors, y: np.ndarray, theta0, dtheta0) -> tuple[np.ndarray, np.ndarray]:
    """The same forms written out again in NumPy, from the formulas of the module docstring."""
    theta0, dtheta0 = np.asarray(theta0, float), np.asarray(dtheta0, float)
    vs, as_ = [], []
    if sensors.estimator == "difference":
        y_prev, v_prev = theta0 - T * dtheta0, dtheta0.copy()
        for row in y:
            v = (row - y_prev) / T
            a = (v - v_prev) / T
            vs.append(v)
            as_.append(a)
            y_prev, v_prev = row, v
    elif sensors.estimator == "filtered":
        alpha = 1 - math.exp(-2 * math.pi * sensors.filter_cutoff_hz * T)
        y_prev = theta0 - T * dtheta0
        vf = [dtheta0.copy() for _ in range(sensors.filter_order)]
        vf_prev = dtheta0.copy()
        af = [np.zeros_like(theta0) for _ in range(sensors.filter_order)]
        for row in y:
            x = (row - y_prev) / T
            for i in range(len(vf)):
                vf[i] = vf[i] + alpha * (x - vf[i])
                x = vf[i]
            x = (vf[-1] - vf_prev) / T
            for i in range(len(af)):
                af[i] = af[i] + alpha * (x - af[i])
                x = af[i]
            vs.append(vf[-1].copy())
            as_.append(af[-1].copy())
            y_prev, vf_prev = row, vf[-1].copy()
    else:
        L = sensors.levant_lipschitz
        z0, z1, z2 = theta0.copy(), dtheta0.copy(), np.zeros_like(theta0)
        for row in y:
            vs.append(z1.copy())
            as_.append(z2.copy())
            e0 = z0 - row
            v0 = z1 - 2.0 * L ** (1 / 3) * np.abs(e0) ** (2 / 3) * np.sign(e0)
            e1 = z1 - v0
            v1 = z2 - 1.5 * L**0.5 * np.abs(e1) ** 0.5 * np.sign(e1)
            z0, z1, z2 = z0 + T * v0, z1 + T * v1, z2 + T * (-1.1 * L * np.sign(z2 - v1))
    return np.array(vs), np.array(as_)


def sine(t, amplitude=0.3, omega=2.0, phase=0.4):
    f = amplitude * np.sin(omega * t + phase)
    df = amplitude * omega * np.cos(omega * t + phase)
    ddf = -amplitude * omega**2 * np.sin(omega * t + phase)
    return f, df, ddf


@pytest.mark.parametrize(
    "sensors",
    [Sensors(estimator="difference"), Sensors(estimator="filtered", filter_order=1),
     Sensors(estimator="filtered", filter_order=3, filter_cutoff_hz=80.0),
     Sensors(estimator="levant", levant_lipschitz=50.0)],
    ids=["difference", "filtered-1", "filtered-3", "levant"],
)  # fmt: skip
def test_each_estimator_is_its_formula(sensors):
    t = np.arange(2000) * T
    rng = np.random.default_rng(1)
    f, df, _ = sine(t[:, None] * np.array([1.0, 1.3]))
    y = f + 1e-5 * rng.standard_normal(f.shape)  # a noisy two-joint signal
    got = run_casadi(sensors, y, f[0], df[0])
    want = run_numpy(sensors, y, f[0], df[0])
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-9)


def test_differences_are_first_order_accurate_on_a_sine():
    t = np.arange(3000) * T
    f, df, ddf = (x[:, None] for x in sine(t))
    v, a = run_casadi(Sensors(estimator="difference"), f, f[0], df[0])
    # Backward differences lag by T/2 (velocity) and T (acceleration): errors of A w^2 T / 2 ...
    assert np.abs(v - df).max() <= 0.3 * 4 * T / 2 * 1.01
    assert np.abs(a[2:] - ddf[2:]).max() <= 0.3 * 8 * T * 1.01
    # ... and not zero: they are estimates
    assert np.abs(v - df).max() > 0.3 * 4 * T / 2 * 0.9


def test_the_filter_has_unit_gain_at_zero_frequency():
    # A ramp's slope and a parabola's curvature come out exactly once the filter settles.
    t = np.arange(4000) * T
    sensors = Sensors(estimator="filtered", filter_order=2, filter_cutoff_hz=20.0)
    v, _ = run_casadi(sensors, (0.7 * t)[:, None], [0.0], [0.0])
    assert abs(v[-1, 0] - 0.7) < 1e-10
    _, a = run_casadi(sensors, (1.5 * t**2 / 2)[:, None], [0.0], [0.0])
    assert abs(a[-1, 0] - 1.5) < 1e-8


def test_the_filter_has_its_frequency_response_on_a_sine():
    # In steady state the velocity estimate of A sin(w t + phi) is Re[H A e^(j(w t + phi))],
    # H = (1 - z^-1) / T * (alpha / (1 - (1 - alpha) z^-1))^order at z = e^(j w T): exact,
    # so the transient (decaying as (1 - alpha)^k) is all that may remain.
    t = np.arange(6000) * T
    omega, fc, order = 2.0, 10.0, 2
    f, df, _ = (x[:, None] for x in sine(t, omega=omega))
    sensors = Sensors(estimator="filtered", filter_order=order, filter_cutoff_hz=fc)
    v, _ = run_casadi(sensors, f, f[0], df[0])
    alpha = 1 - math.exp(-2 * math.pi * fc * T)
    zinv = np.exp(-1j * omega * T)
    H = (1 - zinv) / T * (alpha / (1 - (1 - alpha) * zinv)) ** order
    want = np.real(H * 0.3 * np.exp(1j * (omega * t + 0.4)) / 1j)  # sin = Re[e^(jx) / j]
    np.testing.assert_allclose(v[3000:, 0], want[3000:], atol=1e-10)
    assert np.abs(v[3000:, 0] - df[3000:, 0]).max() > 1e-3  # it lags the true rate


def test_levant_converges_to_the_derivatives_of_a_smooth_signal():
    # L bounds |f'''| = A w^3 = 2.4; in discrete time the errors are of order L T^2 and L T.
    t = np.arange(4000) * T
    f, df, ddf = (x[:, None] for x in sine(t))
    sensors = Sensors(estimator="levant", levant_lipschitz=5.0)
    # started wrong on purpose: it must converge in finite time from any start
    v, a = run_casadi(sensors, f, f[0] + 0.01, df[0] - 0.2)
    late = t >= 2.0
    assert np.abs(v[late] - df[late]).max() < 2e-3
    assert np.abs(a[late] - ddf[late]).max() < 0.1
    early = np.abs(v[:50] - df[:50]).max()
    assert early > 10 * np.abs(v[late] - df[late]).max()  # it did have to converge


def test_levant_is_robust_to_quantisation():
    # Levant's bound: velocity errors of order L^(1/3) q^(2/3) for a measurement error q.
    t = np.arange(4000) * T
    f, df, _ = (x[:, None] for x in sine(t))
    q = 2 * math.pi / 2**16
    y = q * np.floor(f / q + 0.5)
    L = 5.0
    v, _ = run_casadi(Sensors(estimator="levant", levant_lipschitz=L), y, f[0], df[0])
    vd, _ = run_casadi(Sensors(estimator="difference"), y, f[0], df[0])
    late = t >= 2.0
    err_levant = np.abs(v[late] - df[late]).max()
    assert err_levant < 5 * L ** (1 / 3) * q ** (2 / 3)
    assert err_levant < 0.2 * np.abs(vd[late] - df[late]).max()  # a difference is q / T off


def test_initial_states_start_at_the_known_state():
    s = Sensors(estimator="levant")
    np.testing.assert_array_equal(
        estimators.initial_state(s, [1.0, 2.0], [0.1, 0.2], T), [1, 2, 0.1, 0.2, 0, 0]
    )
    assert estimators.state_size(Sensors(estimator="filtered", filter_order=3), 2) == 16
    assert estimators.state_size(Sensors(), 2) == 0
