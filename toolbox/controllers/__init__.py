"""The controllers of DESIGN §5, built by name.

>>> from fivebar_smc.toolbox.controllers import make_controller
>>> make_controller("ifotsmc", surface="full-order").name
'ifotsmc'
"""

from __future__ import annotations

from dataclasses import fields

from ..errors import InputError
from ..storage.records import from_record, to_record
from .base import ControlContext, Controller, for_joints, sig
from .ctc import CTC, CTCParams
from .ifotsmc import IFOTSMC, IFOTSMCModel, IFOTSMCModelParams, IFOTSMCParams
from .model import ControlModel
from .rbf import RBFNetwork
from .smc import SMC, SMCParams
from .sta import STA, STAParams
from .tsmc import TSMC, TSMCParams

#: name -> (controller class, parameter class).
CONTROLLERS = {
    "ifotsmc": (IFOTSMC, IFOTSMCParams),
    "smc": (SMC, SMCParams),
    "tsmc": (TSMC, TSMCParams),
    "ifotsmc-model": (IFOTSMCModel, IFOTSMCModelParams),
    "sta": (STA, STAParams),
    "ctc": (CTC, CTCParams),
}


def make_controller(name: str, surface: str | None = None, **params: object) -> Controller:
    """A controller by name with Table-2 defaults, overridden by ``params``.

    Parameters
    ----------
    name : {"ifotsmc", "smc", "tsmc", "ifotsmc-model", "sta", "ctc"}
        The controller, a key of :data:`CONTROLLERS`: ARBFNN-IFOTSMC, RBFNN-SMC,
        RBFNN-TSMC, the model-based IFOTSMC of Theorem 1, and two modern baselines
        outside the paper: the super-twisting algorithm and computed-torque control.
    surface : {"printed", "full-order"}, optional
        For the IFOTSMC controllers (default ``"full-order"``); an error for the others.
    **params
        Fields of the controller's parameter class.

    Raises
    ------
    InputError
        Unknown controller, surface or parameter, or a value that cannot be computed.
    """
    if name not in CONTROLLERS:
        raise InputError(f"controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    cls, pcls = CONTROLLERS[name]
    allowed = {f.name for f in fields(pcls)}
    if surface is not None:
        if "surface" not in allowed:
            raise InputError(
                f"surface={surface!r}: applies only to ifotsmc and ifotsmc-model, not {name!r}"
            )
        params["surface"] = surface
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise InputError(
            f"{name}: unknown parameter(s) {unknown}; allowed: {', '.join(sorted(allowed))}"
        )
    try:
        return cls(params=pcls(**params))
    except TypeError as exc:
        raise InputError(f"{name}: {exc}") from None


def controller_record(controller: Controller) -> dict:
    """What rebuilds ``controller``: its registry name and every parameter, JSON-ready.

    Parameters
    ----------
    controller : Controller
        A controller of :data:`CONTROLLERS` (as :func:`make_controller` makes it).

    Returns
    -------
    dict
        ``{"name": NAME, "params": {FIELD: VALUE}}`` (see :func:`controller_from_record`).
    """
    return {"name": controller.name, "params": to_record(controller.params)}


def controller_from_record(record: dict) -> Controller:
    """The controller :func:`controller_record` described, with the same parameters.

    Parameters
    ----------
    record : dict
        ``{"name": NAME, "params": {FIELD: VALUE}}``.

    Raises
    ------
    InputError
        An unknown controller, parameter or value, naming it.
    """
    if not isinstance(record, dict) or record.get("name") not in CONTROLLERS:
        name = record.get("name") if isinstance(record, dict) else record
        raise InputError(f"controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    cls, pcls = CONTROLLERS[record["name"]]
    return cls(params=from_record(pcls, record.get("params", {}), "params."))


__all__ = [
    "CONTROLLERS",
    "CTC",
    "IFOTSMC",
    "SMC",
    "STA",
    "TSMC",
    "CTCParams",
    "ControlContext",
    "ControlModel",
    "Controller",
    "IFOTSMCModel",
    "IFOTSMCModelParams",
    "IFOTSMCParams",
    "RBFNetwork",
    "SMCParams",
    "STAParams",
    "TSMCParams",
    "controller_from_record",
    "controller_record",
    "for_joints",
    "make_controller",
    "sig",
]  # fmt: skip
