"""How a closed loop is integrated: one frozen object of settings (DESIGN §6).

:class:`Integration` gathers the method, the step, the tolerances of the variable-step
solvers and the rollout backend, validated once, where it is made; every simulation entry
point takes one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..codegen.rollout import check_save_every
from ..errors import InputError

#: Most internal steps a variable-step solver may take within one output step ``dt``.
MAX_SOLVER_STEPS = 20_000

#: Integration methods: fixed-step RK4, and SUNDIALS' variable-step solvers (for checking).
INTEGRATORS = ("rk4", "cvodes", "idas")
#: Where an RK4 rollout runs: compiled C, or CasADi's virtual machine (the same bits).
BACKENDS = ("compiled", "vm")


@dataclass(frozen=True)
class Integration:
    """Settings of one simulation's integration.

    Parameters
    ----------
    method : {"rk4", "cvodes", "idas"}
        Fixed-step classical Runge-Kutta (default), or a SUNDIALS variable-step
        solver on the same output grid.
    dt : float, optional
        Step of RK4 and the output grid of every method (s); ``None``: the
        scenario's ``dt_s`` (required by :func:`~fivebar_smc.toolbox.sim.simulation.simulate`).
    rtol, atol : float
        Relative and absolute tolerances of the variable-step solvers (ignored by RK4).
    backend : {"compiled", "vm"}
        With RK4: the rollout as compiled C (default; bit-for-bit the virtual
        machine's results) or in CasADi's virtual machine. The variable-step
        solvers always run in the virtual machine.
    save_every : int
        Keep every ``save_every``-th sample of the output grid (default 1: all); it
        must divide the number of steps. The compiled rollout never holds the other
        samples, so a long horizon fits in memory; the kept samples are the bits of a
        full run's, and divergence is checked at them.

    Raises
    ------
    InputError
        A method or backend not allowed, or a step or tolerance that is not a finite number > 0.

    Examples
    --------
    >>> from fivebar_smc.toolbox.sim.integration import Integration
    >>> Integration(method="cvodes", rtol=1e-12, atol=1e-12).method
    'cvodes'
    """

    method: str = "rk4"
    dt: float | None = None
    rtol: float = 1e-8
    atol: float = 1e-10
    backend: str = "compiled"
    save_every: int = 1

    def __post_init__(self) -> None:
        if self.method not in INTEGRATORS:
            raise InputError(f"integrator {self.method!r}: allowed {', '.join(INTEGRATORS)}")
        if self.backend not in BACKENDS:
            raise InputError(f"backend {self.backend!r}: allowed {', '.join(BACKENDS)}")
        for key in ("dt", "rtol", "atol"):
            v = getattr(self, key)
            if key == "dt" and v is None:
                continue
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v <= 0
            ):
                raise InputError(f"{key}={v!r}: must be a finite number > 0")
        check_save_every(self.save_every)

    def key(self) -> tuple:
        """What a built rollout depends on: every field."""
        return (self.method, self.dt, self.rtol, self.atol, self.backend, self.save_every)
