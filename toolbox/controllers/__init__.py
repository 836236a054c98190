"""The controllers of DESIGN §5, built by name.

>>> from fivebar_smc.toolbox.controllers import make_controller
>>> make_controller("ifotsmc", surface="full-order").name
'ifotsmc'
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import json
import typing
from collections.abc import Collection
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..storage.memo import value_or_identity
from ..storage.records import from_record, to_record
from .adaptation import Adaptation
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


#: The entry-point group under which an installed package registers its controllers:
#: ``NAME = "package.module:Class"`` (see ``docs/controllers.md``).
ENTRY_POINT_GROUP = "fivebar_smc.controllers"


def _entry_points() -> dict[str, str]:
    # Read only when a name is not built in: importlib.metadata is a noticeable part of a
    # command's start-up, and the built-in laws never need it.
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


#: Which modules a controller name may import: all (True), none (False), or these names.
ImportPolicy = bool | Collection[str]


def controller_classes(
    name: str, allow_import: ImportPolicy = True
) -> tuple[type[Controller], type | None]:
    """The controller class and its parameter class (None: it takes none) for ``name``.

    Parameters
    ----------
    name : str
        A built-in name (a key of :data:`CONTROLLERS`), a name registered in the entry-point
        group :data:`ENTRY_POINT_GROUP`, or ``"package.module:Class"``: a subclass of
        :class:`Controller` whose class attribute ``Params``, if any, is the dataclass of its
        parameters (``docs/controllers.md``).
    allow_import : bool or collection of str
        Whether a ``package.module:Class`` name may import its module: True (a name the user
        gave), False, or the modules the user allowed. Importing runs the module's code, so a
        name read from a file (a record, a scenario) is refused unless the user allowed its
        module. Built-in and entry-point names (installed packages) are always allowed.

    Raises
    ------
    InputError
        An unknown name, a module not allowed or that cannot be imported, or a class that is
        not a :class:`Controller`, naming it.
    """
    if name in CONTROLLERS:
        return CONTROLLERS[name]
    registered = _entry_points()
    spec = registered.get(name, name)
    allowed = (f"allowed {', '.join(CONTROLLERS)}, a name of the entry-point group "
               f"{ENTRY_POINT_GROUP!r}, or package.module:Class")  # fmt: skip
    module_name, colon, qualname = spec.partition(":")
    if not colon or not module_name or not qualname:
        raise InputError(f"controller {name!r}: {allowed}")
    if name not in registered and not (
        allow_import is True or (allow_import is not False and module_name in allow_import)
    ):
        raise InputError(f"controller {name!r} is named by a file: importing module "
                         f"{module_name!r} would run its code; allow it with --allow-import "
                         f"{module_name} (Python: allow_import=[{module_name!r}])")  # fmt: skip
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(
            f"controller {name!r}: cannot import module {module_name!r} ({exc})"
        ) from None
    for part in qualname.split("."):
        if not hasattr(obj, part):
            raise InputError(f"controller {name!r}: module {module_name!r} has no {qualname!r}")
        obj = getattr(obj, part)
    if not (isinstance(obj, type) and issubclass(obj, Controller)) or inspect.isabstract(obj):
        raise InputError(f"controller {name!r}: {qualname} is not a concrete subclass of "
                         "fivebar_smc.toolbox.controllers.Controller (docs/controllers.md)")  # fmt: skip
    params = getattr(obj, "Params", None)
    if params is not None and not dataclasses.is_dataclass(params):
        raise InputError(f"controller {name!r}: {qualname}.Params must be a dataclass")
    return obj, params


def make_controller(name: str, surface: str | None = None, **params: object) -> Controller:
    """A controller by name with Table-2 defaults, overridden by ``params``.

    Parameters
    ----------
    name : str
        The controller: a key of :data:`CONTROLLERS` (``"ifotsmc"``, ``"smc"``, ``"tsmc"``,
        ``"ifotsmc-model"``, ``"sta"``, ``"ctc"``: ARBFNN-IFOTSMC, RBFNN-SMC, RBFNN-TSMC, the
        model-based IFOTSMC of Theorem 1, and two modern baselines outside the paper, the
        super-twisting algorithm and computed-torque control), or a user's controller
        (:func:`controller_classes`).
    surface : {"printed", "full-order"}, optional
        For the IFOTSMC controllers (default ``"full-order"``); an error for the others.
    **params
        Fields of the controller's parameter class.

    Raises
    ------
    InputError
        Unknown controller, surface or parameter, or a value that cannot be computed.
    """
    cls, pcls = controller_classes(name)
    allowed = {f.name for f in fields(pcls)} if pcls is not None else set()
    if surface is not None:
        if "surface" not in allowed:
            raise InputError(
                f"surface={surface!r}: applies only to ifotsmc and ifotsmc-model, not {name!r}"
            )
        params["surface"] = surface
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise InputError(
            f"{name}: unknown parameter(s) {unknown}; allowed: {', '.join(sorted(allowed)) or 'none'}"
        )
    if pcls is not None:  # a group given as a table (a scenario's [controller]) is read as one
        # The hints only where a table needs them: resolving them compiles every annotation.
        hints = (
            typing.get_type_hints(pcls) if any(isinstance(v, dict) for v in params.values()) else {}
        )
        for key, value in params.items():
            if isinstance(value, dict) and dataclasses.is_dataclass(hints[key]):
                params[key] = from_record(hints[key], value, f"{name}.{key}.")
            elif isinstance(value, list | np.ndarray):
                # Per-joint gains given as a list or an array are kept as the tuple the field
                # declares: the law is then a value, kept by it (controllers.law_key).
                params[key] = tuple(value.tolist() if isinstance(value, np.ndarray) else value)
    try:
        return cls(params=pcls(**params)) if pcls is not None else cls()
    except TypeError as exc:
        raise InputError(f"{name}: {exc}") from None


def as_controller(controller: Controller | str, surface: str | None = None) -> Controller:
    """``controller`` itself, or the law its name makes (:func:`make_controller`, with
    ``surface``): what every function that runs a law takes.

    Raises
    ------
    InputError
        An unknown name, or neither a law nor a name.
    """
    if isinstance(controller, str):
        return make_controller(controller, surface=surface)
    if not all(
        callable(getattr(controller, m, None)) for m in ("state_sizes", "control", "update")
    ):
        raise InputError(
            f"controller={controller!r}: needs a Controller (docs/controllers.md) or a law's "
            f"name ({', '.join(CONTROLLERS)}, or package.module:Class)"
        )
    return controller


def controller_name(controller: Controller) -> str:
    """What :func:`make_controller` rebuilds ``controller`` from: its registry name for a
    built-in, ``"package.module:Class"`` for a user's."""
    builtin = CONTROLLERS.get(getattr(controller, "name", ""))
    if builtin is not None and type(controller) is builtin[0]:
        return controller.name
    return f"{type(controller).__module__}:{type(controller).__qualname__}"


def controller_record(controller: Controller) -> dict:
    """What rebuilds ``controller``: its name (:func:`controller_name`) and every parameter,
    JSON-ready.

    Parameters
    ----------
    controller : Controller
        A controller (as :func:`make_controller` makes it).

    Returns
    -------
    dict
        ``{"name": NAME, "params": {FIELD: VALUE}}`` (see :func:`controller_from_record`).
    """
    params = getattr(controller, "params", None)
    return {"name": controller_name(controller),
            "params": to_record(params) if params is not None else {}}  # fmt: skip


#: The folder holding this package's code: a law defined under it is one of ours (its
#: source is among the computing sources every key and record holds).
_PACKAGES = Path(__file__).resolve().parents[2]


def _law_file(controller: Controller) -> Path | bool | None:
    """The file a user's law's class is defined in; None for a law of this package; False
    where there is none (a class defined in ``__main__`` or a notebook)."""
    try:
        path = inspect.getsourcefile(type(controller))
    except (OSError, TypeError):  # defined in __main__ or a notebook: no file to read
        return False
    if path is None:
        return False
    path = Path(path).resolve()
    return None if path.is_relative_to(_PACKAGES) else path


def law_source_record(controller: Controller) -> dict | None:
    """What identifies a user's law's code (a run's provenance records it, and a run's plan
    is keyed by it): ``{"file", "sha256"}``, the SHA-256 of the file's bytes, both None where
    there is no file to read. None for a law of this package, whose code the package's
    version, commit and sources digest name."""
    path = _law_file(controller)
    if path is None:
        return None
    try:
        digest = None if path is False else hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        digest = None
    return {"file": None if path is False else str(path), "sha256": digest}


def law_key(controller: Controller) -> object:
    """What a process keeps a loop built for ``controller`` under (and its batch rollout and
    its run's plan key): the law itself where it is a value all the way down (a frozen
    dataclass of frozen parameters, :func:`~fivebar_smc.toolbox.storage.memo.is_value`);
    otherwise the law's identity with its record as it is now. A law whose parameters
    were changed in place after a run is then built again, not run as it was, and a law
    that does not hash (a dataclass that is not frozen) runs all the same.

    Parameters
    ----------
    controller : Controller
        Any law; its values are its ``params`` (:func:`controller_record`).

    Returns
    -------
    object
        Hashable, equal for two calls exactly when the law is the same.
    """
    return value_or_identity(
        controller, lambda c: json.dumps(controller_record(c), sort_keys=True, default=repr)
    )


def controller_from_record(record: dict, allow_import: ImportPolicy = False) -> Controller:
    """The controller :func:`controller_record` described, with the same parameters.

    Parameters
    ----------
    record : dict
        ``{"name": NAME, "params": {FIELD: VALUE}}``.
    allow_import : bool or collection of str
        The modules a ``package.module:Class`` name may import (:func:`controller_classes`);
        by default none, since a record is data from a file.

    Raises
    ------
    InputError
        An unknown controller, parameter or value, naming it.
    """
    if not isinstance(record, dict) or not isinstance(record.get("name"), str):
        name = record.get("name") if isinstance(record, dict) else record
        raise InputError(
            f"controller {name!r}: allowed {', '.join(CONTROLLERS)} or package.module:Class"
        )
    cls, pcls = controller_classes(record["name"], allow_import)
    if pcls is None:
        return cls()
    return cls(params=from_record(pcls, record.get("params", {}), "params."))


# Settings read the registry above (controller_classes), so they are imported once it exists.
from .settings import parameter_table, parse_settings  # noqa: E402

__all__ = [
    "CONTROLLERS",
    "CTC",
    "ENTRY_POINT_GROUP",
    "IFOTSMC",
    "SMC",
    "STA",
    "TSMC",
    "Adaptation",
    "CTCParams",
    "ControlContext",
    "ControlModel",
    "Controller",
    "IFOTSMCModel",
    "IFOTSMCModelParams",
    "IFOTSMCParams",
    "ImportPolicy",
    "RBFNetwork",
    "SMCParams",
    "STAParams",
    "TSMCParams",
    "as_controller",
    "controller_classes",
    "controller_from_record",
    "controller_name",
    "controller_record",
    "for_joints",
    "law_key",
    "make_controller",
    "parameter_table",
    "parse_settings",
    "sig",
]  # fmt: skip
