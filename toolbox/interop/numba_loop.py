"""The default closed loop compiled with numba: a peer of our compiled C rollout in the bench.

A port of :mod:`fivebar_smc.toolbox.interop.numpy_loop` (ARBFNN-IFOTSMC with the
full-order surface on a scenario's five-bar, DESIGN §5) as a numba user would write
it, with the algebra of our generated step: scalar loops under ``@njit`` with nothing
allocated in a step, fixed RK4 steps over the desired path given as data
(:func:`~fivebar_smc.toolbox.interop.numpy_loop.reference_samples`), the 2 x 2 solve
written out, the network's layer from two ``exp``, and the dynamics from
:mod:`~fivebar_smc.toolbox.interop.peer_algebra` (the sympy derivation's ``M_a`` and
``C_a`` in the sines and cosines of the actuated angles, the parameter-only values
prepared once per run); nothing comes from CasADi. A batch is ``prange`` over the runs.

numba is optional (the ``bench`` extra) and imported only when a loop is built.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ..controllers.ifotsmc import IFOTSMCParams
from ..sim.plant import environment_values
from ..sim.scenario import Scenario
from .peer_algebra import dynamics_source, rbf_constants

#: The friction models the plant knows, as the integer the compiled right-hand side branches on.
FRICTION_CODES = {"none": 0, "sign": 1, "tanh": 2}
#: Entries of a plant row of :meth:`NumbaClosedLoop.simulate_batch`: 17 parameters, then
#: (Fc, Fv, epsilon, d1, d2, onset) as in ``five_bar_plant(...).values``.
N_PARAMETERS, N_PLANT = 17, 23


def numba_available() -> bool:
    """Whether numba can be imported (the ``bench`` extra is installed).

    Returns
    -------
    bool
    """
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _dynamics(njit: Callable) -> dict[str, Callable]:
    """The plant's and the model's ``prepare`` and ``evaluate`` as njit functions.

    From :func:`~fivebar_smc.toolbox.interop.peer_algebra.dynamics_source`: ``"plant"``
    and ``"plant_prepare"`` give ``M_a`` and ``C_a``, ``"model"`` and ``"model_prepare"``
    ``M_a`` alone (the law needs no Coriolis matrix).
    """
    out = {}
    for name, coriolis in (("plant", True), ("model", False)):
        namespace = {"sqrt": math.sqrt}
        source = dynamics_source(coriolis)
        exec(compile(source, f"<numba_loop.{name}>", "exec"), namespace)
        out[name] = njit(namespace["evaluate"])
        out[f"{name}_prepare"] = njit(namespace["prepare"])
    return out


def _kernels(friction: int, rbf: tuple) -> dict[str, Callable]:
    """The compiled closed loop for one friction model and network: ``simulate`` and
    ``simulate_batch``.

    Built per loop (the friction model, the network's shape and the dynamics are
    compile-time constants of the closures); numba compiles each on its first call.
    """
    import numba
    from numba import prange

    def njit(fn=None, **options):
        # Floating-point division as IEEE (inf, nan), as in C, rather than Python's
        # ZeroDivisionError: no test and branch before every division.
        options.setdefault("error_model", "numpy")
        return numba.njit(**options) if fn is None else numba.njit(fn, **options)

    dyn = _dynamics(njit)
    rhs = _rhs_kernel(njit, friction, rbf, dyn)
    simulate, simulate_batch = _rk4_kernels(njit, prange, rhs, dyn)
    return {"simulate": simulate, "simulate_batch": simulate_batch}


def _rhs_kernel(njit: Callable, friction: int, rbf: tuple, dyn: dict) -> Callable:
    """The closed loop's right-hand side as an njit function, for one friction model
    (:data:`FRICTION_CODES`) and network (:func:`rbf_constants`), compile-time constants.

    ``rhs(t, x, ref, hp, env, hm, gains, psi, out)`` writes ``dx/dt`` into ``out``
    (shape ``(nx,)``): ``x`` the state of :class:`NumbaClosedLoop`, ``ref`` the desired
    ``(theta_d, dtheta_d, ddtheta_d)`` at ``t`` (rad, rad/s, rad/s², shape ``(6,)``), ``hp``
    and ``hm`` the plant's and the model's prepared values (``prepare(p)``), ``env``
    ``(Fc, Fv, epsilon, d1, d2, onset)``, ``gains`` the law's, ``psi`` scratch of one entry
    per node. Nothing is allocated.
    """
    plant, model = dyn["plant"], dyn["model"]
    shared, scale, n_in, line, mid, spacing, g = rbf
    k = line.size

    @njit
    def sig(v, mu):
        return np.sign(v) * abs(v) ** mu

    @njit
    def rhs(t, x, ref, hp, env, hm, gains, psi, out):
        # x = (theta, dtheta, F_hat, theta_hat column-major (k x 2), u_sw, Pi_hat);
        # ref = (theta_d, dtheta_d, ddtheta_d).
        omega1, omega2, mu1, mu2, varpi, inv_gamma, inv_kappa = gains
        sw, pi = 6 + 2 * k, 8 + 2 * k
        th1, th2, w1, w2 = x[0], x[1], x[2], x[3]
        e1, e2 = th1 - ref[0], th2 - ref[1]
        de1, de2 = w1 - ref[2], w2 - ref[3]
        term1 = omega2 * sig(de1, mu2) + omega1 * sig(e1, mu1)
        term2 = omega2 * sig(de2, mu2) + omega1 * sig(e2, mu1)
        # One sine and cosine of each actuated angle serve the model and the plant.
        s11, c11, s21, c21 = math.sin(th1), math.cos(th1), math.sin(th2), math.cos(th2)

        # (22), (23) full-order: u = -M_hat (F_hat - ddtheta_d + term + u_sw).
        a00, a01, a10, a11 = model(s11, c11, s21, c21, w1, w2, hm)
        v1 = x[4] - ref[4] + term1 + x[sw]
        v2 = x[5] - ref[5] + term2 + x[sw + 1]
        u1 = -(a00 * v1 + a01 * v2)
        u2 = -(a10 * v1 + a11 * v2)

        # The plant: M_a dd = tau + d - C_a dtheta - f(dtheta).
        m00, m01, m10, m11, c00, c01, c10, c11_ = plant(s11, c11, s21, c21, w1, w2, hp)
        fc, fv, eps = env[0], env[1], env[2]
        if friction == 1:
            f1 = fc * np.sign(w1) + fv * w1
            f2 = fc * np.sign(w2) + fv * w2
        elif friction == 2:
            f1 = fc * math.tanh(w1 / eps) + fv * w1
            f2 = fc * math.tanh(w2 / eps) + fv * w2
        else:
            f1 = f2 = 0.0
        d1, d2 = (env[3], env[4]) if t >= env[5] else (0.0, 0.0)
        b1 = u1 + d1 - (c00 * w1 + c01 * w2) - f1
        b2 = u2 + d2 - (c10 * w1 + c11_ * w2) - f2
        inv_det = 1.0 / (m00 * m11 - m01 * m10)  # the 2 x 2 solve written out
        dd1 = (m11 * b1 - m01 * b2) * inv_det
        dd2 = (m00 * b2 - m10 * b1) * inv_det

        s1 = dd1 - ref[4] + term1
        s2 = dd2 - ref[5] + term2
        out[0], out[1], out[2], out[3] = w1, w2, dd1, dd2
        # Psi from |z|^2 and sum z, z = (e, de, theta_d, dtheta_d, ddtheta_d): rbf_constants.
        squares = e1 * e1 + e2 * e2 + de1 * de1 + de2 * de2
        total = e1 + e2 + de1 + de2
        for j in range(6):
            squares += ref[j] * ref[j]
            total += ref[j]
        if shared:
            c = line[mid]
            psi[mid] = math.exp(scale * (squares - 2 * c * total + n_in * c * c))
            beta = min(max(scale * (2 * n_in * c * spacing - 2 * spacing * total), -700.0), 700.0)
            up = math.exp(beta)
            down = 1.0 / up
            for j in range(1, max(mid, k - 1 - mid) + 1):
                if mid + j < k:
                    psi[mid + j] = psi[mid + j - 1] * (up * g[j])
                if mid - j >= 0:
                    psi[mid - j] = psi[mid - j + 1] * (down * g[j])
        else:
            for j in range(k):
                c = line[j]
                psi[j] = math.exp(scale * (squares - 2 * c * total + n_in * c * c))
        # (18) F_hat_dot = theta_hat^T Psi and (26) theta_hat_dot = Psi s^T / kappa.
        f_hat1 = f_hat2 = 0.0
        for j in range(k):
            f_hat1 += x[6 + j] * psi[j]
            f_hat2 += x[6 + k + j] * psi[j]
            out[6 + j] = psi[j] * s1 * inv_kappa
            out[6 + k + j] = psi[j] * s2 * inv_kappa
        out[4], out[5] = f_hat1, f_hat2
        out[sw] = (x[pi] + varpi) * np.sign(s1)  # (24)
        out[sw + 1] = (x[pi + 1] + varpi) * np.sign(s2)
        out[pi] = abs(s1) * inv_gamma  # (25)
        out[pi + 1] = abs(s2) * inv_gamma

    return rhs


def _rk4_kernels(njit: Callable, prange: Callable, rhs: Callable, dyn: dict) -> tuple:
    """``simulate`` (fixed RK4 steps of ``rhs`` over the desired path given per step) and
    ``simulate_batch`` (``simulate`` over runs in parallel), as njit functions; see
    :meth:`NumbaClosedLoop.simulate` and :meth:`NumbaClosedLoop.simulate_batch`. The
    parameter-only values are prepared once per run and the work arrays allocated once
    per run, none in the steps."""
    plant_prepare, model_prepare = dyn["plant_prepare"], dyn["model_prepare"]

    @njit
    def simulate(x0, refs, dt, p, env, p_hat, gains, k):
        hp, hm = plant_prepare(p), model_prepare(p_hat)
        n = x0.size
        x, xs = x0.copy(), np.empty(n)
        k1, k2, k3, k4, psi = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(k)
        half, sixth = dt / 2, dt / 6
        for step in range(refs.shape[0]):
            t = step * dt
            rhs(t, x, refs[step, 0], hp, env, hm, gains, psi, k1)
            for i in range(n):
                xs[i] = x[i] + half * k1[i]
            rhs(t + half, xs, refs[step, 1], hp, env, hm, gains, psi, k2)
            for i in range(n):
                xs[i] = x[i] + half * k2[i]
            rhs(t + half, xs, refs[step, 1], hp, env, hm, gains, psi, k3)
            for i in range(n):
                xs[i] = x[i] + dt * k3[i]
            rhs(t + dt, xs, refs[step, 2], hp, env, hm, gains, psi, k4)
            for i in range(n):
                x[i] = x[i] + sixth * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        return x

    @njit(parallel=True)
    def simulate_batch(x0s, plants, models, refs, dt, gains, k):
        out = np.empty_like(x0s)
        for b in prange(x0s.shape[0]):
            p, env = plants[b, :N_PARAMETERS], plants[b, N_PARAMETERS:]
            out[b] = simulate(x0s[b], refs, dt, p, env, models[b], gains, k)
        return out

    return simulate, simulate_batch


class NumbaClosedLoop:
    """ARBFNN-IFOTSMC (full-order) on the five-bar of ``scenario``, compiled with numba.

    The closed loop of :class:`~fivebar_smc.toolbox.interop.numpy_loop.NumpyClosedLoop`:
    state ``x = (theta, dtheta, F_hat, theta_hat (k x 2, column-major), u_sw, Pi_hat)``,
    ``nx = 10 + 2 k`` for ``k`` RBF nodes (rad, rad/s, rad/s², -, rad/s², rad/s³). Building
    one generates the dynamics' source (about a second); numba compiles each method's
    kernel on its first call, whose wall time is kept in ``compile_s``.

    Parameters
    ----------
    scenario : Scenario
        Gives the true plant (``plant``), its friction model and values, the disturbance
        step and the controller's model (``estimated_plant()``).
    params : IFOTSMCParams
        The controller's parameters; the surface must be ``"full-order"`` and the network
        must take the 10 inputs ``z = (e, de, theta_d, dtheta_d, ddtheta_d)``.

    Attributes
    ----------
    compile_s : dict of str -> float
        Seconds the first call of ``"simulate"`` and of ``"simulate_batch"`` took
        (compilation and that call's run); filled when each is first called.
    nx : int
        Length of the state.

    Raises
    ------
    ValueError
        ``params`` not full-order ARBFNN-IFOTSMC parameters, or a network not of 10 inputs.
    ImportError
        numba is not installed.
    """

    def __init__(self, scenario: Scenario, params: IFOTSMCParams) -> None:
        if not isinstance(params, IFOTSMCParams) or params.surface != "full-order":
            raise ValueError("the numba port implements ARBFNN-IFOTSMC with the full-order surface")
        if params.rbf.inputs != 10:
            raise ValueError(f"the numba port's network takes 10 inputs, not {params.rbf.inputs}")
        if not scenario.as_torques:
            raise ValueError("the numba port applies friction and the disturbance as torques")
        self.sc, self.cp = scenario, params
        self._kernels = _kernels(FRICTION_CODES[scenario.friction.model], rbf_constants(params))
        self.p = scenario.plant.vector()
        self.env = environment_values(scenario)  # (Fc, Fv, epsilon, d1, d2, onset)
        self.p_hat = scenario.estimated_plant().vector()
        # One tuple of floats: numba types it once, whatever the fields' Python types; the
        # divisions by gamma and kappa as products by their reciprocals, as in our step.
        self.gains = tuple(
            float(v)
            for v in (params.omega1, params.omega2, params.mu1, params.mu2, params.varpi,
                      1.0 / params.gamma, 1.0 / params.kappa)
        )  # fmt: skip
        self.nodes = params.rbf.nodes
        self.nx = 10 + 2 * params.rbf.nodes
        self.compile_s: dict[str, float] = {}

    def _call(self, name: str, *args):
        if name in self.compile_s:
            return self._kernels[name](*args)
        start = time.perf_counter()
        out = self._kernels[name](*args)
        self.compile_s[name] = time.perf_counter() - start
        return out

    def _refs(self, refs: np.ndarray) -> np.ndarray:
        refs = np.ascontiguousarray(refs, float)
        if refs.ndim != 3 or refs.shape[1:] != (3, 6):
            raise ValueError(f"refs: shape {refs.shape}, expected (steps, 3, 6)")
        return refs

    def _states(self, x: np.ndarray, ndim: int) -> np.ndarray:
        x = np.ascontiguousarray(x, float)
        if x.ndim != ndim or x.shape[-1] != self.nx:
            raise ValueError(
                f"states: shape {x.shape}, expected {'(B, ' if ndim == 2 else '('}{self.nx})"
            )
        return x

    def simulate(self, x0: np.ndarray, refs: np.ndarray, dt: float) -> np.ndarray:
        """The state after ``refs.shape[0]`` fixed RK4 steps from ``x0`` (one compiled loop).

        Parameters
        ----------
        x0 : ndarray, shape (nx,)
            Initial state (see the class).
        refs : ndarray, shape (steps, 3, 6)
            ``(theta_d, dtheta_d, ddtheta_d)`` (rad, rad/s, rad/s²) at ``t``, ``t + dt/2`` and
            ``t + dt`` of every step, from
            :func:`~fivebar_smc.toolbox.interop.numpy_loop.reference_samples`.
        dt : float
            Step (s).

        Returns
        -------
        ndarray, shape (nx,)
            The final state, at ``t = steps * dt``.
        """
        x0, refs = self._states(x0, 1), self._refs(refs)
        return self._call("simulate", x0, refs, float(dt), self.p, self.env, self.p_hat,
                          self.gains, self.nodes)  # fmt: skip

    def simulate_batch(
        self, x0s: np.ndarray, plants: np.ndarray, models: np.ndarray, refs: np.ndarray, dt: float
    ) -> np.ndarray:
        """Final states of ``B`` runs on one desired path, in parallel (``prange`` over the runs).

        The friction model is the scenario's; its values, the disturbance and every
        parameter come per run.

        Parameters
        ----------
        x0s : ndarray, shape (B, nx)
            Initial states.
        plants : ndarray, shape (B, 23)
            Each run's true plant: the 17 parameters of
            :data:`fivebar_smc.derivation.FIVE_BAR_PARAMETER_NAMES` (m, kg, kg m²), then
            ``(Fc, Fv, epsilon, d1, d2, onset)`` (N m, N m s, rad/s, N m, N m, s), the layout of
            ``five_bar_plant(scenario, functions).values``.
        models : ndarray, shape (B, 17)
            Each run's controller model parameters (``five_bar_control_model(...).values``).
        refs : ndarray, shape (steps, 3, 6)
            The desired path, as for :meth:`simulate`.
        dt : float
            Step (s).

        Returns
        -------
        ndarray, shape (B, nx)
            The final states.
        """
        x0s, refs = self._states(x0s, 2), self._refs(refs)
        plants = np.ascontiguousarray(plants, float)
        models = np.ascontiguousarray(models, float)
        b = x0s.shape[0]
        if plants.shape != (b, N_PLANT) or models.shape != (b, N_PARAMETERS):
            raise ValueError(
                f"plants {plants.shape} and models {models.shape}: expected ({b}, {N_PLANT}) "
                f"and ({b}, {N_PARAMETERS})"
            )
        return self._call("simulate_batch", x0s, plants, models, refs, float(dt), self.gains,
                          self.nodes)  # fmt: skip
