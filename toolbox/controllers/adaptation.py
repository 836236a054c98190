"""Robust adaptation: the standard remedies for parameter drift, as options of any adaptive law.

The paper's laws adapt by pure integration, ``Pi_hat' = gamma^-1 |s|`` (25) and
``theta_hat' = kappa^-1 Psi s^T`` (26): wherever ``s`` is not exactly zero the estimates
move, and ``Pi_hat`` can only grow. Over a long horizon they drift without bound
(DESIGN §16). The literature's remedies each change the rate ``r`` of an estimate
``x_hat`` (``x_hat' = r`` as printed):

* **sigma-modification** (leakage; Ioannou & Kokotovic 1983): ``r - sigma x_hat``;
* **e-modification** (Narendra & Annaswamy 1987): ``r - nu |s| x_hat`` (``||s||`` for the
  weights), a leakage that fades as the error does;
* **dead zone** on ``|s|``: no adaptation of joint ``i`` while ``|s_i| <= delta``;
* **projection** onto ``[0, gain_bound]`` for a gain and onto the ball
  ``||theta_hat||_F <= weight_bound`` for the weights (Ioannou & Sun §8.5): the rate
  outward at the boundary is removed, and the law uses the estimate clipped to the set,
  so the gain or weights it applies (and that results report) never leave it;
* **decreasing gain inside a band** (Plestan, Shtessel, Bregeault & Poznyak 2010):
  ``Pi_hat' = gamma^-1 |s| sgn(|s| - epsilon)``, held at or above 0: the gain grows while
  ``|s|`` is outside the band and shrinks inside it.

Every option is off by default, so a law with the default :class:`Adaptation` is the
paper's law, expression for expression. The built-in laws keep the options' six values as
constant states of their own (:meth:`Adaptation.initial_values`), so changing a value
builds nothing; with ``every_term`` a law also computes the terms of the options that are
off, at their neutral values (0, or an unreachable bound), which leave the rate as printed
to the last bit: one compiled loop then serves every setting of every option (the report's
study of the remedies), at about twice the cost of a step. Each is written once here, in CasADi, so it runs in every
backend, the SIMD lanes and the exported C controller. A user's law applies them with
:func:`gain_rate`, :func:`used_gain`, :func:`weight_rate` and :func:`used_weights`
(``docs/controllers.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError

#: The options' values, in the order a law keeps them as states.
VALUE_NAMES = ("sigma", "e_mod", "dead_zone", "gain_bound", "weight_bound", "band")
#: The value of an unset bound: finite (a state must be) and beyond any estimate.
UNBOUNDED = 1e300


@dataclass(frozen=True)
class Adaptation:
    """Which robust modifications an adaptive law's estimates get; all off by default.

    Attributes
    ----------
    sigma : float
        sigma >= 0 of the sigma-modification ``x_hat' = r - sigma x_hat`` (1/s), for the
        gain and the weights; 0: off.
    e_mod : float
        nu >= 0 of the e-modification ``x_hat' = r - nu |s| x_hat`` (per joint for a gain,
        ``||s||`` for the weights; 1/(s times the unit of s)); 0: off.
    dead_zone : float
        delta >= 0: no adaptation of joint ``i`` while ``|s_i| <= delta`` (the unit of
        ``s``); 0: off.
    gain_bound : float or None
        Projection of a gain estimate onto ``[0, gain_bound]`` (its unit), > 0; None: off.
    weight_bound : float or None
        Projection of the weights onto the ball ``||theta_hat||_F <= weight_bound``, > 0;
        None: off.
    band : float
        epsilon >= 0: inside ``|s_i| < epsilon`` a gain estimate decreases,
        ``Pi_hat' = gamma^-1 |s| sgn(|s| - epsilon)``, held at or above 0 (the unit of
        ``s``); 0: off. Applies to gains only.
    every_term : bool
        While any option is on, compute every option's term, those off at their neutral
        values: the same bits as without, one compiled loop for every setting, a slower
        step (default False: only the options that are on).

    Raises
    ------
    InputError
        A value that is negative or not finite, or a bound that is not > 0.
    """

    sigma: float = 0.0
    e_mod: float = 0.0
    dead_zone: float = 0.0
    gain_bound: float | None = None
    weight_bound: float | None = None
    band: float = 0.0
    every_term: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.every_term, bool):
            raise InputError(f"adaptation.every_term={self.every_term!r}: needs true or false")
        for key in ("sigma", "e_mod", "dead_zone", "band"):
            v = getattr(self, key)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v >= 0)
            ):
                raise InputError(f"adaptation.{key}={v!r}: must be a finite number >= 0")
        for key in ("gain_bound", "weight_bound"):
            v = getattr(self, key)
            if v is not None and (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v > 0)
            ):
                raise InputError(f"adaptation.{key}={v!r}: must be a finite number > 0, or "
                                 "unset (no projection)")  # fmt: skip

    @property
    def active(self) -> tuple[str, ...]:
        """The options that are on, by name (empty: the law as printed)."""
        return tuple(k for k in VALUE_NAMES if getattr(self, k) not in (0.0, None))

    def state_size(self) -> int:
        """How many constant states a law keeps for the options: 6 when any is on, else 0."""
        return len(VALUE_NAMES) if self.active else 0

    def with_states(self, sizes: dict[str, int]) -> dict[str, int]:
        """A law's ``state_sizes`` with the options' constant states appended (as
        ``"adaptation"``) while any option is on."""
        return {**sizes, "adaptation": self.state_size()} if self.active else sizes

    def with_initial_values(self, z: np.ndarray) -> np.ndarray:
        """A law's initial states ``z`` (the options' last, :meth:`with_states`) with the
        options' values set."""
        if self.active:
            z[-self.state_size() :] = self.initial_values()
        return z

    def initial_values(self) -> np.ndarray:
        """The options' values in the order of :data:`VALUE_NAMES` (an unset bound as
        :data:`UNBOUNDED`): the initial (and constant) states a law keeps them in."""
        return np.array([UNBOUNDED if getattr(self, k) is None else float(getattr(self, k))
                         for k in VALUE_NAMES])  # fmt: skip


def _terms(a: Adaptation) -> tuple[str, ...]:
    """The options whose terms a law computes: those on, or every one with ``every_term``."""
    if not a.active:
        return ()
    return VALUE_NAMES if a.every_term else a.active


def _values(a: Adaptation, values: ca.SX | None) -> dict:
    """The options' values: the law's constant states ``values`` (shape (6,)), or ``a``'s own
    numbers where the law keeps none."""
    if values is None:
        return dict(zip(VALUE_NAMES, a.initial_values().tolist(), strict=True))
    return {k: values[i] for i, k in enumerate(VALUE_NAMES)}


def gain_rate(
    a: Adaptation, estimate: ca.SX, rate: ca.SX, s: ca.SX, values: ca.SX | None = None
) -> ca.SX:
    """The rate of a per-joint gain estimate under the options of ``a``.

    Parameters
    ----------
    a : Adaptation
        The options.
    estimate : casadi.SX, shape (n, 1)
        The gain estimate's state, ``Pi_hat``.
    rate : casadi.SX, shape (n, 1)
        Its rate as the law prints it, ``gamma^-1 |s|`` (>= 0).
    s : casadi.SX, shape (n, 1)
        The sliding variable.
    values : casadi.SX, shape (6,), optional
        The options' values as the law's constant states (default: ``a``'s numbers).

    Returns
    -------
    casadi.SX, shape (n, 1)
        ``rate`` itself when every option is off.
    """
    if not a.active:
        return rate
    v, on = _values(a, values), _terms(a)
    # Each term leaves the rate as it is at its neutral value: sgn(|s| - 0) and (|s| > 0)
    # differ from 1 only where s = 0, and there the printed rate is 0 too.
    if "band" in on:  # Plestan et al.: shrink inside the band, never below zero
        rate = rate * ca.sign(ca.fabs(s) - v["band"])
        rate = ca.if_else(estimate > 0, rate, ca.fmax(rate, 0))
    if "dead_zone" in on:
        rate = rate * (ca.fabs(s) > v["dead_zone"])
    if "sigma" in on:
        rate = rate - v["sigma"] * estimate
    if "e_mod" in on:
        rate = rate - v["e_mod"] * ca.fabs(s) * estimate
    if "gain_bound" in on:  # projection: no rate outward at the bound
        rate = ca.if_else(ca.logic_or(estimate < v["gain_bound"], rate < 0), rate, 0)
    return rate


def used_gain(a: Adaptation, estimate: ca.SX, values: ca.SX | None = None) -> ca.SX:
    """The gain the law applies (and results report): the estimate clipped to
    ``[0, gain_bound]`` while any option is on (the estimate itself, which the options keep
    at or above 0, where no bound is set), else the estimate itself."""
    if "gain_bound" not in _terms(a):
        return estimate
    return ca.fmin(ca.fmax(estimate, 0), _values(a, values)["gain_bound"])


def weight_rate(
    a: Adaptation, weights: ca.SX, rate: ca.SX, s: ca.SX, values: ca.SX | None = None
) -> ca.SX:
    """The rate of a network's weights under the options of ``a``.

    Parameters
    ----------
    a : Adaptation
        The options (``band`` and ``gain_bound`` do not apply to weights).
    weights : casadi.SX, shape (nodes n, 1)
        The weights ``theta_hat``, column-major (one column of ``nodes`` per joint).
    rate : casadi.SX, shape (nodes n, 1)
        Their rate as the law prints it, ``vec(kappa^-1 Psi s^T)``.
    s : casadi.SX, shape (n, 1)
        The sliding variable.
    values : casadi.SX, shape (6,), optional
        The options' values as the law's constant states (default: ``a``'s numbers).

    Returns
    -------
    casadi.SX, shape (nodes n, 1)
        ``rate`` itself when every option is off.
    """
    if not a.active:
        return rate
    v, on = _values(a, values), _terms(a)
    n = s.numel()
    nodes = weights.numel() // n
    if "dead_zone" in on:  # column j of the weights belongs to joint j
        mask = ca.fabs(s) > v["dead_zone"]
        rate = ca.vec(ca.reshape(rate, nodes, n) * ca.repmat(mask.T, nodes, 1))
    if "sigma" in on:
        rate = rate - v["sigma"] * weights
    if "e_mod" in on:
        rate = rate - v["e_mod"] * ca.norm_2(s) * weights
    if "weight_bound" in on:
        # Projection: the outward part removed on the ball's surface. The denominator is
        # never below the bound's square (infinite for an unset bound), so a zero start
        # divides by it.
        bound = v["weight_bound"]
        squared, inner, bound2 = ca.sumsqr(weights), ca.dot(weights, rate), bound * bound
        outward = ca.logic_and(squared >= bound2, inner > 0)
        rate = rate - ca.if_else(outward, inner / ca.fmax(squared, bound2), 0) * weights
    return rate


def used_weights(a: Adaptation, weights: ca.SX, values: ca.SX | None = None) -> ca.SX:
    """The weights the law applies (and results report): scaled into the ball
    ``||theta_hat||_F <= weight_bound`` while any option is on (unscaled without a bound),
    else the weights themselves."""
    if "weight_bound" not in _terms(a):
        return weights
    norm, bound = ca.norm_fro(weights), _values(a, values)["weight_bound"]
    return weights * ca.if_else(norm > bound, bound / norm, 1)
