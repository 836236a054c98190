"""The passes a fixed step goes through before it runs: one place, in one order.

A *fixed step* is a CasADi function ``(x, t, p, r) -> (x_next, y)`` and its ``final``
``(t, x, p, r) -> y``. Every backend runs the same rewritten arithmetic, so they agree
bit for bit:

1. :func:`~fivebar_smc.toolbox.codegen.reciprocals.divisions_as_products`: every division
   by a value becomes a product with its reciprocal, computed once (the virtual machine,
   the compiled C and the lanes all run this form);
2. :func:`~fivebar_smc.toolbox.codegen.hoisting.hoist_parameters`: the values that depend
   on the parameters alone move to a ``prepare`` function computed once a run (the
   compiled backends);
3. scheduling, on the generated text: the compiled C's statements reordered to keep fewer
   values live (:func:`~fivebar_smc.toolbox.codegen.schedule.scheduled_source`), the lanes
   emitted in :func:`~fivebar_smc.toolbox.codegen.schedule.depth_first_order`. Neither
   changes an operation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from ..storage.memo import by_identity, memo
from .hoisting import PREPARE, HoistedStep, hoist_parameters
from .reciprocals import divisions_as_products

__all__ = ["PREPARE", "Lowered", "lowered"]


@dataclass(frozen=True, eq=False)
class Lowered:
    """A fixed step after the passes that change its graph.

    Attributes
    ----------
    step : casadi.Function
        Its divisions as products (pass 1): what every backend computes.
    """

    step: ca.Function

    @cached_property
    def hoisted(self) -> HoistedStep:
        """Pass 2 on :attr:`step`: its parameter-only values apart (built when first asked)."""
        return hoist_parameters(self.step)


_LOWERED = memo("lowered fixed steps", 64)


def lowered(step: ca.Function) -> Lowered:
    """``step`` through passes 1 and 2 (built once a process for each step function)."""
    return by_identity(_LOWERED, step, (), lambda: Lowered(divisions_as_products(step)))
