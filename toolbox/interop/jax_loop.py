"""The default closed loop in JAX: a peer of our compiled loop in the benchmark.

ARBFNN-IFOTSMC with the full-order surface on a scenario's five-bar: the closed
loop of :mod:`~fivebar_smc.toolbox.interop.numpy_loop` (the same state, law,
adaptive laws, fixed RK4 steps and sampled references: the same equations),
written as a JAX user would: float64; the dynamics from the sympy derivation by
``sympy.lambdify(..., "jax")``; a run is ``jax.jit`` of a ``jax.lax.scan`` over the
steps. A batch is the same step on arrays whose last axis is the runs, so every
operation of a step acts on a contiguous vector of runs, compiled as one program.
That is what ``jax.vmap(..., in_axes=-1, out_axes=-1)`` of a run would be, except
that vmap puts the batch axis first for the 2 x 2 products (batched ``dot``s), which
measured about 1.15 times slower (1000 runs of 2000 steps on 2 cores).

JAX is optional (the ``bench`` extra): it is imported only inside the functions
that use it, and :func:`jax_available` says whether it can be.

Building a :class:`JaxClosedLoop` turns on JAX's ``jax_enable_x64``, a
process-wide setting: from then on every JAX computation in the process defaults
to 64-bit floats and integers, not only this module's.
"""

from __future__ import annotations

import importlib.util
import time

import numpy as np
import sympy as sp

from fivebar_smc.derivation.models import five_bar, five_bar_kinematics

from ..controllers.ifotsmc import IFOTSMCParams
from ..sim.plant import environment_values
from ..sim.scenario import Scenario

#: Length of a plant's parameter vector: the 17 physical parameters, then (Fc, Fv, eps, d1, d2, onset).
PLANT_SIZE = 23
#: Length of a controller model's parameter vector (the 17 physical parameters).
MODEL_SIZE = 17


def jax_available() -> bool:
    """Whether JAX (``jax`` and ``jaxlib``) is installed, without importing it.

    Returns
    -------
    bool
        True when both packages can be imported.
    """
    return all(importlib.util.find_spec(name) is not None for name in ("jax", "jaxlib"))


def _jax_dynamics() -> dict[str, object]:
    """The passive angles, ``M_a`` and ``C_a`` as JAX functions by ``sympy.lambdify``.

    The arguments are those of :func:`~fivebar_smc.toolbox.dynamics.checks.sympy_backend`
    (the 17 parameters last), each of one shape ``runs``; ``M_a`` and ``C_a`` return
    arrays of shape (2, 2, *runs), ``passive`` a list of two.
    """
    linkage, kin = five_bar().derive(), five_bar_kinematics()
    q, params = list(linkage.q), list(linkage.parameters)
    return {
        "passive": sp.lambdify([*kin.theta_a, *params], list(kin.passive), "jax", cse=True),
        "M_a": sp.lambdify([*q, *params], linkage.M_a, "jax", cse=True),
        "C_a": sp.lambdify([*q, *linkage.dtheta_a, *params], linkage.C_a, "jax", cse=True),
    }


def _final_state_function(friction_model: str, cp: IFOTSMCParams):
    """``final(x0, refs, plant, model, dt) -> x``, traceable by JAX (not jitted).

    Every vector has its entries on the first axis and the runs on the trailing ones:
    ``x0`` (nx, *runs), ``plant`` (23, *runs), ``model`` (17, *runs), with ``runs``
    empty for one run or ``(B,)`` for a batch; ``refs`` (steps, 3, 6) and ``dt`` (s)
    are shared.
    """
    import jax
    import jax.numpy as jnp

    f = _jax_dynamics()
    k = cp.rbf.nodes
    centres = cp.rbf.centres()

    def along_runs(a, runs):
        return jnp.broadcast_to(a.reshape(a.shape + (1,) * len(runs)), a.shape + runs)

    def matvec(A, v):
        # A (n, m, *runs) times v (m, *runs): `@` would take the last two axes as the matrix.
        return (A * v[None]).sum(axis=1)

    def solve2(M, b):
        # Cramer's rule, elementwise over the runs; jnp.linalg.solve wants the runs first and
        # factorises each 2 x 2 matrix by a LAPACK call (slower than the three products).
        # M_a is well conditioned in the workspace.
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        return jnp.stack([M[1, 1] * b[0] - M[0, 1] * b[1], M[0, 0] * b[1] - M[1, 0] * b[0]]) / det

    def sig(v, mu):
        return jnp.sign(v) * jnp.abs(v) ** mu

    def q_of(theta, p):
        pas = f["passive"](theta[0], theta[1], *p)
        return theta[0], pas[0], theta[1], pas[1]

    def acceleration(t, theta, dtheta, tau, plant):
        p, (fc, fv, eps), d, onset = plant[:17], plant[17:20], plant[20:22], plant[22]
        q = q_of(theta, p)
        M = f["M_a"](*q, *p)
        C = f["C_a"](*q, dtheta[0], dtheta[1], *p)
        # The friction model is structure (fixed per build), its values are data.
        if friction_model == "sign":
            fr = fc * jnp.sign(dtheta) + fv * dtheta
        elif friction_model == "tanh":
            fr = fc * jnp.tanh(dtheta / eps) + fv * dtheta
        else:
            fr = jnp.zeros_like(dtheta)
        dist = jnp.where(t >= onset, d, 0.0)
        return solve2(M, tau + dist - matvec(C, dtheta) - fr)

    def rhs(t, x, ref, plant, model):
        runs = x.shape[1:]
        theta, dtheta = x[0:2], x[2:4]
        F_hat, u_sw, Pi_hat = x[4:6], x[6 + 2 * k : 8 + 2 * k], x[8 + 2 * k :]
        W_T = x[6 : 6 + 2 * k].reshape(2, k, *runs)  # theta_hat is column-major: rows of W^T
        ref = along_runs(ref, runs)
        th_d, dth_d, ddth_d = ref[0:2], ref[2:4], ref[4:6]
        e, de = theta - th_d, dtheta - dth_d
        term = cp.omega2 * sig(de, cp.mu2) + cp.omega1 * sig(e, cp.mu1)
        M_hat = f["M_a"](*q_of(theta, model), *model)
        u = -matvec(M_hat, F_hat - ddth_d + term + u_sw)  # (22), (23) full-order
        dd = acceleration(t, theta, dtheta, u, plant)
        s = dd - ddth_d + term
        z = jnp.concatenate([e, de, th_d, dth_d, ddth_d])
        c = centres.reshape(centres.shape + (1,) * len(runs))
        psi = jnp.exp(-jnp.sum((z[None] - c) ** 2, axis=1) / (2 * cp.rbf.width**2))
        return jnp.concatenate([
            dtheta, dd,
            matvec(W_T, psi),  # (18)
            (s[:, None] * psi[None]).reshape(2 * k, *runs) / cp.kappa,  # (26), column-major
            (Pi_hat + cp.varpi) * jnp.sign(s),  # (24)
            jnp.abs(s) / cp.gamma,  # (25)
        ])  # fmt: skip

    def final(x0, refs, plant, model, dt):
        def step(x, inputs):
            i, (r0, rh, r1) = inputs
            t = i * dt
            k1 = rhs(t, x, r0, plant, model)
            k2 = rhs(t + dt / 2, x + dt / 2 * k1, rh, plant, model)
            k3 = rhs(t + dt / 2, x + dt / 2 * k2, rh, plant, model)
            k4 = rhs(t + dt, x + dt * k3, r1, plant, model)
            return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

        steps = jnp.arange(refs.shape[0], dtype=jnp.float64)
        x, _ = jax.lax.scan(step, x0, (steps, refs))
        return x

    return final


class JaxClosedLoop:
    """ARBFNN-IFOTSMC (full-order) on the five-bar of ``scenario``, in JAX.

    The state is that of :class:`~fivebar_smc.toolbox.interop.numpy_loop.NumpyClosedLoop`,
    ``x = (theta[2], dtheta[2], F_hat[2], theta_hat (nodes x 2, column-major), u_sw[2],
    Pi_hat[2])`` in rad, rad/s, rad/s², rad/s³, rad/s², rad/s³: ``nx = 10 + 2 nodes``
    entries. Building it
    derives the dynamics with sympy (about a second) and turns on ``jax_enable_x64`` for
    the whole process (see the module's docstring); each method compiles on its first
    call with new shapes.

    Parameters
    ----------
    scenario : Scenario
        Gives the true plant, the friction and the disturbance (their values are
        :attr:`plant_values`; the friction model fixes the build, also for
        :meth:`simulate_batch`) and the controller's model (``scenario.estimated_plant()``).
    params : IFOTSMCParams
        The controller's parameters (surface must be ``"full-order"``).

    Attributes
    ----------
    nx : int
        Length of the state.
    plant_values : ndarray, shape (23,)
        The scenario's plant: the 17 parameters in the order of
        ``fivebar_smc.derivation.FIVE_BAR_PARAMETER_NAMES``, then
        ``(Fc, Fv, eps, d1, d2, onset)`` (N m, N m s, rad/s, N m, N m, s).
    model_values : ndarray, shape (17,)
        The controller's model parameters, same order.
    compile_s : dict of str -> float
        Seconds JAX took to trace and compile (XLA) ``"simulate"`` and
        ``"simulate_batch"``, for their latest new shapes; a method not yet called
        has no entry.

    Raises
    ------
    ValueError
        ``params.surface`` is not ``"full-order"``.
    """

    def __init__(self, scenario: Scenario, params: IFOTSMCParams) -> None:
        if params.surface != "full-order":
            raise ValueError("the JAX port implements the full-order surface")
        if not scenario.as_torques:
            raise ValueError("the JAX port applies friction and the disturbance as torques")
        import jax

        jax.config.update("jax_enable_x64", True)  # process-wide: see the module docstring
        self.sc, self.cp = scenario, params
        self.nx = 10 + 2 * params.rbf.nodes
        self.plant_values = np.concatenate([scenario.plant.vector(), environment_values(scenario)])
        self.model_values = scenario.estimated_plant().vector()
        self.compile_s: dict[str, float] = {}
        # One function serves both methods: the batch only adds a trailing axis of runs.
        self._final = jax.jit(_final_state_function(scenario.friction.model, params))
        self._compiled: dict[tuple, object] = {}

    def _call(self, name: str, *args: np.ndarray) -> np.ndarray:
        """Run ``name`` on ``args``, compiling (timed into ``compile_s``) for new shapes."""
        key = (name, *(a.shape for a in args))
        if key not in self._compiled:
            start = time.perf_counter()
            self._compiled[key] = self._final.lower(*args).compile()
            self.compile_s[name] = time.perf_counter() - start
        return np.asarray(self._compiled[key](*args))

    def _refs(self, refs: np.ndarray) -> np.ndarray:
        refs = np.asarray(refs, float)
        if refs.ndim != 3 or refs.shape[1:] != (3, 6):
            raise ValueError(f"refs: shape {refs.shape}, expected (steps, 3, 6)")
        return refs

    def simulate(self, x0: np.ndarray, refs: np.ndarray, dt: float) -> np.ndarray:
        """The state after ``refs.shape[0]`` fixed RK4 steps of the scenario's closed loop.

        Parameters
        ----------
        x0 : ndarray, shape (nx,)
            Initial state (layout in the class docstring).
        refs : ndarray, shape (steps, 3, 6)
            The desired ``(theta_d, dtheta_d, ddtheta_d)`` (rad, rad/s, rad/s²) at t,
            t + dt/2 and t + dt of each step, e.g. from
            :func:`~fivebar_smc.toolbox.interop.numpy_loop.reference_samples`.
        dt : float
            Step (s); step ``i`` starts at ``t = i dt``.

        Returns
        -------
        ndarray, shape (nx,)
            The final state.
        """
        x0 = np.asarray(x0, float)
        if x0.shape != (self.nx,):
            raise ValueError(f"x0: shape {x0.shape}, expected ({self.nx},)")
        args = (self.plant_values, self.model_values, np.float64(dt))
        return self._call("simulate", x0, self._refs(refs), *args)

    def simulate_batch(
        self,
        x0s: np.ndarray,
        plants: np.ndarray,
        models: np.ndarray,
        refs: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """The final states of ``B`` runs, each with its own plant, model and initial state.

        The runs share the reference, the step and the friction model (the scenario's);
        inside, they are one vectorised computation, the runs on the last axis.

        Parameters
        ----------
        x0s : ndarray, shape (B, nx)
            Initial states.
        plants : ndarray, shape (B, 23)
            True plants, laid out as :attr:`plant_values` (the ``values`` of
            :func:`~fivebar_smc.toolbox.sim.plant.five_bar_plant`).
        models : ndarray, shape (B, 17)
            The controllers' model parameters (the ``values`` of
            :func:`~fivebar_smc.toolbox.sim.plant.five_bar_control_model`).
        refs : ndarray, shape (steps, 3, 6)
            The desired trajectory, as in :meth:`simulate`.
        dt : float
            Step (s).

        Returns
        -------
        ndarray, shape (B, nx)
            The final states.
        """
        x0s, plants, models = (np.asarray(a, float) for a in (x0s, plants, models))
        b = x0s.shape[0] if x0s.ndim == 2 else -1
        for name, a, n in (("x0s", x0s, self.nx), ("plants", plants, PLANT_SIZE),
                           ("models", models, MODEL_SIZE)):  # fmt: skip
            if a.shape != (b, n):
                raise ValueError(f"{name}: shape {a.shape}, expected (B, {n}) with one B")
        # Transposed copies put the runs on the last, contiguous axis.
        x0_t, plants_t, models_t = (np.ascontiguousarray(a.T) for a in (x0s, plants, models))
        out = self._call("simulate_batch", x0_t, self._refs(refs), plants_t, models_t,
                         np.float64(dt))  # fmt: skip
        return out.T
