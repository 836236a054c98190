"""Gains as runtime parameters, and the space a tuner searches (DESIGN §14).

A loop is built once per structure and run for many parameter values; the plant's
masses and the controller's model already enter as parameters. For tuning, the
gains must too: :func:`symbolic_gains` gives a copy of a controller whose named
gains are CasADi symbols, so one compiled rollout serves every gain vector.

:data:`SEARCH_SPACES` declares, for each built-in controller, the gains a tuner
varies and their bounds. The bounds span roughly two decades around Table 2's
values (the modern baselines' around their defaults), on a log scale because a
gain's effect is multiplicative. The exponents (``mu1``, ``mu2``, TSMC's
``alpha``) and the RBF network's layout stay fixed: they choose the law's form,
and the surfaces' theorems tie them together (DESIGN §5).

>>> from fivebar_smc.toolbox.controllers.gains import SEARCH_SPACES
>>> [g.field for g in SEARCH_SPACES["ctc"]]
['Kp', 'Kd']
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields, replace
from typing import Literal

import casadi as ca
import numpy as np

from ..errors import InputError
from .base import Controller

SCALES = ("log", "linear")


@dataclass(frozen=True)
class GainRange:
    """One tuned gain: a field of the controller's parameters and its bounds.

    A per-joint gain (a tuple field such as ``K_V``) is tuned as one value for every
    joint, as ``--set K_V=20`` sets it.

    Attributes
    ----------
    field : str
        The parameter's name, as ``simulate --set`` takes it.
    low, high : float
        Bounds, ``0 < low < high`` for a log scale, ``low < high`` for a linear one,
        in the parameter's units.
    scale : {"log", "linear"}
        How the search samples the range (default ``"log"``).

    Raises
    ------
    InputError
        Bounds that are not finite, not ordered, or not positive on a log scale.
    """

    field: str
    low: float
    high: float
    scale: Literal["log", "linear"] = "log"

    def __post_init__(self) -> None:
        if self.scale not in SCALES:
            raise InputError(f"gain {self.field}: scale={self.scale!r}: allowed 'log', 'linear'")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise InputError(
                f"gain {self.field}: bounds ({self.low!r}, {self.high!r}): need finite low < high"
            )
        if self.scale == "log" and self.low <= 0:
            raise InputError(f"gain {self.field}: low={self.low!r}: a log scale needs low > 0")

    def to_search(self, value: float) -> float:
        """``value`` in the coordinate the search moves in (log10 on a log scale)."""
        return math.log10(value) if self.scale == "log" else value

    def from_search(self, x: np.ndarray) -> np.ndarray:
        """Search coordinates back to gain values, within the bounds: ``10 ** log10(high)``
        can round above ``high`` (40.00000000000001 for 40), which is not a gain of the range."""
        x = np.asarray(x, float)
        return np.clip(10.0**x if self.scale == "log" else x, self.low, self.high)

    def at_bound(self, value: float, fraction: float) -> bool:
        """Whether ``value`` lies within ``fraction`` of the range (in search coordinates)
        of either bound: a search that ended there wanted more than the range allows."""
        x, low, high = (self.to_search(v) for v in (value, self.low, self.high))
        return min(abs(x - low), abs(x - high)) <= fraction * (high - low)


_SURFACE = (
    GainRange("omega1", 1.0, 400.0),
    GainRange("omega2", 0.5, 100.0),
    GainRange("varpi", 0.01, 10.0),
)
_NETWORK = GainRange("kappa", 0.05, 50.0)

#: The declared search space of each built-in controller (see the module docstring).
SEARCH_SPACES: dict[str, tuple[GainRange, ...]] = {
    "ifotsmc": (*_SURFACE, GainRange("gamma", 0.005, 5.0), _NETWORK),
    "ifotsmc-model": (*_SURFACE, GainRange("Xi", 0.5, 50.0)),
    "smc": (
        GainRange("alpha", 1.0, 100.0),
        GainRange("K", 0.5, 50.0),
        GainRange("K_V", 2.0, 200.0),
        _NETWORK,
    ),
    "tsmc": (
        GainRange("beta_inv", 0.2, 20.0),
        GainRange("K_V", 2.0, 200.0),
        GainRange("Xi", 0.5, 50.0),
        GainRange("varpi", 0.01, 10.0),
        _NETWORK,
    ),
    "sta": (
        GainRange("lam", 1.0, 100.0),
        GainRange("k1", 5.0, 500.0),
        GainRange("k2", 100.0, 10_000.0),
    ),
    "ctc": (GainRange("Kp", 10.0, 10_000.0), GainRange("Kd", 1.0, 200.0)),
}


def search_space(controller: Controller) -> tuple[GainRange, ...]:
    """The space a tuner searches for ``controller``: its class's ``SEARCH_SPACE`` attribute (a
    tuple of :class:`GainRange`, how a user's law declares one), else the built-in space of its
    registry name (:data:`SEARCH_SPACES`).

    Parameters
    ----------
    controller : Controller
        The law to tune.

    Returns
    -------
    tuple of GainRange

    Raises
    ------
    InputError
        A controller without a declared space (pass one to the tuner instead).
    """
    declared = getattr(type(controller), "SEARCH_SPACE", None)
    if declared is not None:
        if not (isinstance(declared, tuple) and declared
                and all(isinstance(g, GainRange) for g in declared)):  # fmt: skip
            raise InputError(f"controller {controller.name!r}: SEARCH_SPACE={declared!r}; "
                             "allowed a non-empty tuple of GainRange")  # fmt: skip
        return declared
    if controller.name not in SEARCH_SPACES:
        raise InputError(
            f"controller {controller.name!r} has no declared search space: give its class a "
            "SEARCH_SPACE = (GainRange(...), ...) or pass the gains (tune --gain FIELD=LOW:HIGH); "
            f"built-in spaces: {', '.join(SEARCH_SPACES)}"
        )
    return SEARCH_SPACES[controller.name]


def gain_values(controller: Controller, names: tuple[str, ...]) -> np.ndarray:
    """The controller's current values of the gains ``names`` (a per-joint gain's first entry).

    Raises
    ------
    InputError
        A name that is not a numeric field of the controller's parameters, or a per-joint
        gain whose joints differ (it could not be tuned as one value).
    """
    numeric = {f.name for f in fields(controller.params)}
    out = []
    for name in names:
        value = getattr(controller.params, name, None) if name in numeric else None
        items = value if isinstance(value, tuple) else (value,)
        if not items or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in items
        ):
            raise InputError(f"{controller.name}: {name!r} is not a numeric gain of its parameters")
        if len(set(items)) > 1:
            raise InputError(
                f"{controller.name}: {name}={value!r}: per-joint values differ; a tuner varies "
                "one value for every joint"
            )
        out.append(float(items[0]))
    return np.array(out)


def symbolic_gains(controller: Controller, names: tuple[str, ...]) -> tuple[Controller, ca.SX]:
    """A copy of ``controller`` whose gains ``names`` are CasADi symbols, and those symbols.

    The copy is for building a loop only: its parameters skip their checks (a symbol is
    not a number), so the values later fed to the symbols must be checked as parameters
    (:func:`with_gains` does).

    Parameters
    ----------
    controller : Controller
        A controller whose parameters hold the gains ``names``.
    names : tuple of str
        Fields of its parameters; a per-joint field gets one symbol for every joint.

    Returns
    -------
    controller : Controller
        The copy.
    gains : SX, shape (len(names),)
        The symbols, in the order of ``names``.
    """
    gain_values(controller, names)  # every name a numeric gain
    symbols = ca.SX.sym("gains", len(names))
    params = copy.copy(controller.params)  # a frozen dataclass: set past __setattr__ (see above)
    for k, name in enumerate(names):
        old = getattr(params, name)
        new = tuple(symbols[k] for _ in old) if isinstance(old, tuple) else symbols[k]
        object.__setattr__(params, name, new)
    return replace(controller, params=params), symbols


def with_gains(controller: Controller, values: dict[str, float]) -> Controller:
    """``controller`` with the gains ``values`` (a per-joint gain set on every joint), checked
    as its parameter class checks them.

    Raises
    ------
    InputError
        A value its parameter class refuses.
    """
    changes = {}
    for name, value in values.items():
        old = getattr(controller.params, name)
        changes[name] = tuple(float(value) for _ in old) if isinstance(old, tuple) else float(value)
    return replace(controller, params=replace(controller.params, **changes))
