"""The default closed loop in JAX: a peer of our compiled loop in the benchmark.

ARBFNN-IFOTSMC with the full-order surface on a scenario's five-bar: the closed
loop of :mod:`~fivebar_smc.toolbox.interop.numpy_loop` (the same state, law,
adaptive laws, fixed RK4 steps and sampled references: the same equations),
written as a JAX user would: float64; a run is ``jax.jit`` of a ``jax.lax.scan`` over the
steps. A batch is the same step on arrays whose last axis is the runs, so every
operation of a step acts on a contiguous vector of runs, compiled as one program,
split over the devices when there are several (:func:`spread_over_cores`). That is
what ``jax.vmap(..., in_axes=-1, out_axes=-1)`` of a run would be, written out.

The algebra is our generated step's, as a competent user writes it: the dynamics from
:mod:`~fivebar_smc.toolbox.interop.peer_algebra` (``M_a`` and ``C_a`` in the sines and
cosines of the actuated angles, no ``atan2``, the parameter-only values prepared once
per run, before the steps), the 2 x 2 products and solve written out, the network's
layer from two ``exp``.

JAX is optional (the ``bench`` extra): it is imported only inside the functions
that use it, and :func:`jax_available` says whether it can be.

Building a :class:`JaxClosedLoop` turns on JAX's ``jax_enable_x64``, a
process-wide setting: from then on every JAX computation in the process defaults
to 64-bit floats and integers, not only this module's.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time

import numpy as np

from ..controllers.ifotsmc import IFOTSMCParams
from ..sim.plant import environment_values
from ..sim.scenario import Scenario
from .peer_algebra import activations, dynamics_source, rbf_constants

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


def spread_over_cores(cores: int | None = None) -> bool:
    """Ask XLA for one CPU device per core, so that :meth:`JaxClosedLoop.simulate_batch`
    splits its runs over them (XLA runs one program's elementwise loops on one thread).

    Sets ``--xla_force_host_platform_device_count`` in ``XLA_FLAGS``, which JAX reads when
    it starts: a process-wide setting, and only possible before JAX is imported.

    Parameters
    ----------
    cores : int, optional
        Devices to ask for; default ``os.cpu_count()``.

    Returns
    -------
    bool
        Whether the setting will take effect: False when JAX is already imported or
        ``XLA_FLAGS`` already sets the device count (left as it is).
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "jax" in sys.modules or "xla_force_host_platform_device_count" in flags:
        return False
    n = cores or os.cpu_count() or 1
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()
    return True


def _over_devices(*arrays: np.ndarray) -> tuple:
    """``arrays`` (runs on the last axis) split along the runs over JAX's devices, when
    there are several and they divide the runs evenly; else as they are."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = jax.devices()
    if len(devices) < 2 or arrays[0].shape[-1] % len(devices):
        return arrays
    mesh = Mesh(np.array(devices), ("runs",))
    return tuple(
        jax.device_put(a, NamedSharding(mesh, PartitionSpec(*[None] * (a.ndim - 1), "runs")))
        for a in arrays
    )


def _jax_dynamics() -> dict[str, object]:
    """The plant's and the model's ``prepare`` and ``evaluate`` as JAX-traceable functions.

    From :func:`~fivebar_smc.toolbox.interop.peer_algebra.dynamics_source` with ``sqrt``
    bound to ``jax.numpy.sqrt``: ``"plant"`` and ``"plant_prepare"`` give ``M_a`` and
    ``C_a``, ``"model"`` and ``"model_prepare"`` ``M_a`` alone.
    """
    import jax.numpy as jnp

    out = {}
    for name, coriolis in (("plant", True), ("model", False)):
        namespace = {"sqrt": jnp.sqrt}
        exec(compile(dynamics_source(coriolis), f"<jax_loop.{name}>", "exec"), namespace)
        out[name], out[f"{name}_prepare"] = namespace["evaluate"], namespace["prepare"]
    return out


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
    rbf = rbf_constants(cp)
    inv_gamma, inv_kappa = 1.0 / cp.gamma, 1.0 / cp.kappa

    def along_runs(a, runs):
        return jnp.broadcast_to(a.reshape(a.shape + (1,) * len(runs)), a.shape + runs)

    def sig(v, mu):
        return jnp.sign(v) * jnp.abs(v) ** mu

    def times(m, v):
        # A 2 x 2 matrix given row-major (four arrays of runs) times v (2, *runs).
        return jnp.stack([m[0] * v[0] + m[1] * v[1], m[2] * v[0] + m[3] * v[1]])

    def friction(w, fc, fv, eps):
        # The friction model is structure (fixed per build), its values are data.
        if friction_model == "sign":
            return fc * jnp.sign(w) + fv * w
        if friction_model == "tanh":
            return fc * jnp.tanh(w / eps) + fv * w
        return jnp.zeros_like(w)

    def rhs(t, x, ref, env, hp, hm):
        runs = x.shape[1:]
        theta, dtheta = x[0:2], x[2:4]
        F_hat, u_sw, Pi_hat = x[4:6], x[6 + 2 * k : 8 + 2 * k], x[8 + 2 * k :]
        W_T = x[6 : 6 + 2 * k].reshape(2, k, *runs)  # theta_hat is column-major: rows of W^T
        ref = along_runs(ref, runs)
        e, de = theta - ref[0:2], dtheta - ref[2:4]
        term = cp.omega2 * sig(de, cp.mu2) + cp.omega1 * sig(e, cp.mu1)
        # One sine and cosine of each actuated angle serve the model and the plant.
        sc = (jnp.sin(theta[0]), jnp.cos(theta[0]), jnp.sin(theta[1]), jnp.cos(theta[1]))
        u = -times(f["model"](*sc, dtheta[0], dtheta[1], hm), F_hat - ref[4:6] + term + u_sw)
        m = f["plant"](*sc, dtheta[0], dtheta[1], hp)  # M_a, then C_a, row-major
        b = (u + jnp.where(t >= env[5], env[3:5], 0.0) - times(m[4:], dtheta)
             - friction(dtheta, env[0], env[1], env[2]))  # fmt: skip
        inv_det = 1.0 / (m[0] * m[3] - m[1] * m[2])  # the 2 x 2 solve written out
        dd = jnp.stack(
            [(m[3] * b[0] - m[1] * b[1]) * inv_det, (m[0] * b[1] - m[2] * b[0]) * inv_det]
        )
        s = dd - ref[4:6] + term
        z = jnp.concatenate([e, de, ref])  # (e, de, theta_d, dtheta_d, ddtheta_d)
        psi = jnp.stack(
            activations(rbf, jnp.sum(z * z, axis=0), jnp.sum(z, axis=0), jnp.exp, jnp.clip)
        )
        return jnp.concatenate([
            dtheta, dd,
            (W_T * psi[None]).sum(axis=1),  # (18)
            (s[:, None] * psi[None]).reshape(2 * k, *runs) * inv_kappa,  # (26), column-major
            (Pi_hat + cp.varpi) * jnp.sign(s),  # (24)
            jnp.abs(s) * inv_gamma,  # (25)
        ])  # fmt: skip

    def final(x0, refs, plant, model, dt):
        # The parameter-only values once per run, outside the steps.
        env, hp, hm = plant[17:], f["plant_prepare"](plant[:17]), f["model_prepare"](model)

        def step(x, inputs):
            i, (r0, rh, r1) = inputs
            t = i * dt
            k1 = rhs(t, x, r0, env, hp, hm)
            k2 = rhs(t + dt / 2, x + dt / 2 * k1, rh, env, hp, hm)
            k3 = rhs(t + dt / 2, x + dt / 2 * k2, rh, env, hp, hm)
            k4 = rhs(t + dt, x + dt * k3, r1, env, hp, hm)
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
        final = _final_state_function(scenario.friction.model, params)
        # The batch is the run vmapped over a trailing axis of runs (x0 (nx, B), plant
        # (23, B), model (17, B)); the path and the step are shared.
        self._jitted = {
            "simulate": jax.jit(final),
            "simulate_batch": jax.jit(
                jax.vmap(final, in_axes=(-1, None, -1, -1, None), out_axes=-1)
            ),
        }
        self._compiled: dict[tuple, object] = {}

    def _call(self, name: str, *args: np.ndarray) -> np.ndarray:
        """Run ``name`` on ``args``, compiling (timed into ``compile_s``) for new shapes."""
        key = (name, *(a.shape for a in args))
        if key not in self._compiled:
            start = time.perf_counter()
            self._compiled[key] = self._jitted[name].lower(*args).compile()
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
        x0_t, plants_t, models_t = _over_devices(
            *(np.ascontiguousarray(a.T) for a in (x0s, plants, models))
        )
        out = self._call("simulate_batch", x0_t, self._refs(refs), plants_t, models_t,
                         np.float64(dt))  # fmt: skip
        return out.T
