"""Any described mechanism: its generated functions, cached, and its parameters (DESIGN §15).

:func:`load_mechanism` reads a built-in mechanism by name (``five-bar``,
``two-link-arm``, ``three-link-arm``, ``four-bar``) or a user's description file
(``FILE.toml``, see ``docs/mechanisms.md``) and returns a :class:`Mechanism`. Its
:meth:`~Mechanism.functions` are derived (sympy) and generated (CasADi) once per
description text, derivation source and library versions, then loaded from the
cache.

How a mechanism's functions are made is its :class:`Implementation`, chosen here and
nowhere else (:data:`IMPLEMENTATIONS`): every description is derived (``"generated"``)
except the built-in five-bar, which keeps its dedicated closed-form functions
(``"five_bar_closed_form"``, :mod:`fivebar_smc.toolbox.dynamics.functions`), so its
figures are those of the paper reproduction. Every stage asks the :class:`Mechanism`
(its functions, parameters, model, start, MuJoCo model, report) and never tests which
mechanism it has.
"""

from __future__ import annotations

import functools
import json
import math
import re
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from fivebar_smc.derivation.description_files import (
    DescriptionError,
    builtin_mechanisms,
    builtin_source,
    description_text,
)

from ..errors import InputError, ModelWarning
from ..storage.cache import cached_build, hash_key
from ..storage.memo import memo
from .c_export import PREFIX, CTarget, c_name, five_bar_target
from .mechanism_record import RECORD_FORMAT, MechanismRecord
from .model import (
    GENERATION_SOURCES,
    FiveBarModel,
    MechanismModel,
    derivation_versions,
    functions_entry,
    load_functions,
)
from .model import functions_key as five_bar_functions_key
from .parameters import FiveBarParameters
from .signatures import mechanism_signatures

if TYPE_CHECKING:
    from fivebar_smc.derivation.description import MechanismDescription

_HERE = Path(__file__).resolve().parent
#: What the generated functions of a described mechanism are made from.
MECHANISM_SOURCES: tuple[Path, ...] = (*GENERATION_SOURCES, _HERE / "mechanism_functions.py")
#: What a described mechanism's record is made from: the parser, and the record's builder.
RECORD_SOURCES: tuple[Path, ...] = (*MECHANISM_SOURCES, _HERE / "mechanism_record.py")
FIVE_BAR = "five-bar"
#: What a described mechanism's ``report_data.json`` holds besides the derivation's figures
#: (2: its summary, closure branches and solver, so a warm report parses nothing).
REPORT_DATA_FORMAT = 2


@dataclass(frozen=True)
class Implementation:
    """How a mechanism's functions are made, and what its runs take from that choice.

    Attributes
    ----------
    name : {"generated", "five_bar_closed_form"}
        Derived from the description (sympy, then CasADi), or the paper's five-bar's
        dedicated closed-form functions (:mod:`fivebar_smc.toolbox.dynamics.functions`).
    serial_margin : bool
        Whether a run also stops near a serial (type-1) singularity, not only where the
        dynamics fail (:func:`~fivebar_smc.toolbox.sim.plant.mechanism_plant`): the
        five-bar's workspace of DESIGN §3.
    model_gravity : bool
        Whether the controllers' model holds ``G_a``. The paper's model (38) has none: its
        five-bar lies in the horizontal plane, where ``G_a`` is zero.
    start_position_m : tuple of float, optional
        The end-effector point (m) a run starts from when its scenario gives no initial
        state (the five-bar: 1 cm above the default circle's top, DESIGN §4); None: the
        desired path's start.
    mujoco : {"described", "five-bar"}
        The MuJoCo model of a run with ``plant="mujoco"``: built from the description, or
        the five-bar's hand-written one (:class:`~fivebar_smc.toolbox.dynamics.mujoco_model.MujocoFiveBar`).
    report : {"mechanism", "paper"}
        The report ``derive`` writes: a description's (``reports/mechanisms/NAME.md``), or
        the paper's derivation (``reports/derivation.md``, with its own checks).
    ik_iterates : bool
        Whether its ``ik`` is Newton's steps, unrolled (a desired path's derivatives then
        come from the implicit function theorem, not by AD through every step), or a
        closed form (the five-bar's elbows-out solution).
    """

    name: str
    serial_margin: bool = False
    model_gravity: bool = True
    start_position_m: tuple[float, ...] | None = None
    mujoco: str = "described"
    report: str = "mechanism"
    ik_iterates: bool = True


GENERATED = Implementation("generated")
FIVE_BAR_CLOSED_FORM = Implementation("five_bar_closed_form", serial_margin=True,
                                      model_gravity=False, start_position_m=(0.066, 0.21),
                                      mujoco="five-bar", report="paper",
                                      ik_iterates=False)  # fmt: skip
#: The one place an implementation other than :data:`GENERATED` is chosen, by source.
IMPLEMENTATIONS: dict[str, Implementation] = {builtin_source(FIVE_BAR): FIVE_BAR_CLOSED_FORM}


def is_papers_mechanism(source: str) -> bool:
    """Whether the description of ``source`` (a :attr:`Mechanism.source`) is the paper's
    five-bar, the built-in one: what the default circle and the report were made for (a
    user's file named ``five-bar`` is not)."""
    return IMPLEMENTATIONS.get(source) is FIVE_BAR_CLOSED_FORM


@dataclass(frozen=True)
class Mechanism:
    """A mechanism read from its description, with its parameters' defaults and roles.

    Attributes
    ----------
    record : MechanismRecord
        What its runs need of the description, as data (no sympy).
    text : str
        The description's TOML, as read (what the cache key hashes).
    source : str
        ``"built-in NAME"`` or the file's path.
    """

    record: MechanismRecord
    text: str
    source: str

    @functools.cached_property
    def description(self) -> MechanismDescription:
        """The parsed description, for what needs its algebra (a derivation, its report, its
        checks, its MuJoCo model); parsed here, on first use, since a run needs only
        :attr:`record`."""
        from fivebar_smc.derivation.description import parse_description  # imports sympy

        return parse_description(self.text, self.source)

    @property
    def name(self) -> str:
        """The mechanism's name."""
        return self.record.name

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.record.n

    @property
    def task_size(self) -> int:
        """Size of the end-effector's task space: 2 (a point), 3 (with orientation) or 0."""
        return self.record.task_size

    @functools.cached_property
    def implementation(self) -> Implementation:
        """How its functions are made (:data:`IMPLEMENTATIONS`; by default derived)."""
        return IMPLEMENTATIONS.get(self.source, GENERATED)

    @property
    def _five_bar_closed_form(self) -> bool:
        return self.implementation is FIVE_BAR_CLOSED_FORM

    def model(self, values: np.ndarray, functions: dict | None = None) -> MechanismModel:
        """The mechanism with parameters bound, evaluated through its functions (its
        initial states and ``fivebar-smc dynamics`` use it).

        Parameters
        ----------
        values : ndarray, shape (n_p,)
            The parameters, in the order of :attr:`parameter_names`.
        functions : dict of str -> casadi.Function, optional
            These functions instead of :meth:`functions`'s (e.g. those a caller holds).
        """
        functions = functions or self.functions()
        if self._five_bar_closed_form:  # its messages name the five-bar's links
            names = dict(zip(self.parameter_names, map(float, values), strict=True))
            return FiveBarModel(FiveBarParameters(**names), functions)
        return MechanismModel(functions, values)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The parameters, in the order of every generated function's ``p``."""
        return tuple(self.record.defaults)

    @property
    def defaults(self) -> np.ndarray:
        """The parameters' default values, shape (n_p,)."""
        return np.array(list(self.record.defaults.values()), dtype=float)

    @functools.cached_property
    def gravity_index(self) -> tuple[int, ...]:
        """Indices into ``p`` of the parameters that are gravity alone (e.g. ``g``)."""
        roles = self.record.roles
        return tuple(i for i, n in enumerate(self.parameter_names) if roles[n] == {"gravity"})

    @functools.cached_property
    def geometry_index(self) -> tuple[int, ...]:
        """Indices into ``p`` of the parameters that fix the kinematics (lengths, bases)."""
        return tuple(self.parameter_names.index(g) for g in self.record.geometry)

    @functools.cached_property
    def uncertain_names(self) -> tuple[str, ...]:
        """The parameters a sweep may vary: those that fix neither the kinematics nor gravity
        (masses, inertias, centres of mass)."""
        fixed = {*self.geometry_index, *self.gravity_index}
        return tuple(n for i, n in enumerate(self.parameter_names) if i not in fixed)

    @property
    def com_index(self) -> tuple[int, ...]:
        """Indices into ``p`` of the centre-of-mass distances (what ``r_hat = s r`` scales)."""
        return tuple(self.parameter_names.index(c) for c in self.record.com)

    def values(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """The parameter vector with ``overrides`` applied, checked where the links need it.

        Parameters
        ----------
        overrides : mapping of str -> float, optional
            New values of named parameters.

        Raises
        ------
        InputError
            An unknown name, a value that is not finite, or a link whose length, mass or
            inertia is not > 0, or whose centre of mass leaves it, at these values.
        """
        # Kept per description and overrides: the links' check substitutes into every link's
        # expressions, which costs more than a run's setup otherwise does.
        key = (self.text, self.source, tuple(sorted((overrides or {}).items())))
        if key not in _VALUES:
            _VALUES[key] = self._values(overrides or {})
        return _VALUES[key].copy()

    def _values(self, overrides: Mapping[str, float]) -> np.ndarray:
        values = dict(self.record.defaults)
        for key, v in overrides.items():
            if key not in values:
                raise InputError(f"parameters.{key}: not a parameter of {self.name}; allowed: "
                                 f"{', '.join(values)}")  # fmt: skip
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"parameters.{key}={v!r}: must be a finite number")
            values[key] = float(v)
        try:
            self.record.check_values(values, "at these parameters")
        except DescriptionError as exc:
            raise InputError(f"parameters: {exc}") from None
        return np.array(list(values.values()), dtype=float)

    @functools.cached_property
    def unscaled_com(self) -> tuple[tuple[str, str], ...]:
        """``(link, com)`` of the links whose centre of mass names no parameter of its own
        (``record.com``): a number, or an expression of lengths such as ``a1/2``, which
        :meth:`estimated` cannot scale."""
        own = set(self.record.com)
        return tuple((key, fields["com"]) for key, fields in self.record.links
                     if not own & set(re.findall(r"[A-Za-z_]\w*", fields["com"])))  # fmt: skip

    def estimated(self, values: np.ndarray, com_scale: float) -> np.ndarray:
        """A model's parameters: ``values`` with every centre-of-mass distance times
        ``com_scale`` (the paper's ``r_hat = 0.9 r``).

        Warns
        -----
        ModelWarning
            ``com_scale`` is not 1 and a link's centre of mass names no parameter of its own
            (:attr:`unscaled_com`): the model is exact there, which nothing else would say.
        """
        out = np.array(values, dtype=float)
        out[list(self.com_index)] *= com_scale
        self.warn_unscaled_com(com_scale)
        return out

    def warn_unscaled_com(self, com_scale: float) -> None:
        """Warn where ``com_scale`` (not 1) cannot reach a link's centre of mass
        (:attr:`unscaled_com`), as :meth:`estimated` does.

        Warns
        -----
        ModelWarning
            :meth:`unscaled_com_note`, where there is one.
        """
        note = self.unscaled_com_note(com_scale)
        if note:
            warnings.warn(note, ModelWarning, stacklevel=3)

    def unscaled_com_note(self, com_scale: float) -> str | None:
        """What :meth:`warn_unscaled_com` says, or None (``com_scale`` 1, or every centre of
        mass a parameter of its own): a run kept in a stored plan says it again from this."""
        if com_scale == 1.0 or not self.unscaled_com:
            return None
        (key, com), others = self.unscaled_com[0], len(self.unscaled_com) - 1
        more = f" (and {others} other link{'s' * (others > 1)})" if others else ""
        return (f"mechanism {self.name!r}: {key}.com = {com!r}{more} names no parameter of its "
                f"own, so estimate_com_scale={com_scale:g} leaves it as it is and the "
                'controllers\' model is exact there; to scale it, give it one (com = "c1", '
                "with c1 in [parameters])")  # fmt: skip

    def unit(self, parameter: str) -> str:
        """The SI unit of a parameter, from where the description uses it: the unit of a link
        field that is the parameter alone (``mass = "m_a1"``: kg), else of the one role it has
        (a length or a base: m; in gravity, rad inside a ``sin``, ``cos`` or ``tan`` and
        m/s^2 outside one: ``tilt`` and ``g`` of ``g * sin(tilt)``), else ``-`` (not known)."""
        fields = {"length": "m", "com": "m", "mass": "kg", "inertia": "kg m^2"}
        for _, link in self.record.links:
            for field, unit in fields.items():
                if link[field].strip() == parameter:  # the file's text: " m1" is m1
                    return unit
        roles = self.record.roles[parameter]
        for role, unit in (("mass", "kg"), ("inertia", "kg m^2")):
            if roles == {role}:
                return unit
        if roles == {"gravity"}:
            return "rad" if parameter in self._gravity_angles else "m/s^2"
        return "m" if roles <= {"geometry", "com"} else "-"

    @functools.cached_property
    def _gravity_angles(self) -> frozenset[str]:
        """The names in the argument of a ``sin``, ``cos`` or ``tan`` of ``gravity_m_s2``."""
        gravity = tomllib.loads(self.text).get("gravity_m_s2", ())
        inside = re.findall(r"\b(?:sin|cos|tan)\(([^()]*)\)", " ".join(map(str, gravity)))
        return frozenset(re.findall(r"[A-Za-z_]\w*", " ".join(inside)))

    def example_theta(self) -> tuple[float, ...]:
        """A valid configuration to show (rad): the description's ``ik_seed_rad``, else 0.5 rad
        for every actuated joint."""
        return self.record.ik_seed or (0.5,) * self.n

    @property
    def c_prefix(self) -> str:
        """What every external symbol of its exported C starts with (its dynamics' and its
        deployed controllers'): ``fivebar_`` for the paper's five-bar, else its name as a C
        name (:func:`~fivebar_smc.toolbox.dynamics.c_export.c_name`: ``2r-arm.v2`` ->
        ``m2r_arm_v2``), then ``_``."""
        return PREFIX if self._five_bar_closed_form else c_name(self.name) + "_"

    def c_target(self) -> CTarget:
        """What ``fivebar-smc export --mechanism`` writes: ``NAME_dynamics.c``, symbols
        ``NAME_*`` (:attr:`c_prefix`), the parameters' defaults."""
        if self._five_bar_closed_form:
            return five_bar_target()
        prefix = self.c_prefix
        flag = self.name if self.source.startswith("built-in") else self.source
        return CTarget(
            basename=f"{prefix}dynamics",
            prefix=prefix,
            title=f"the {self.name}",
            signatures=mechanism_signatures(self.record),
            parameters=tuple(
                (n, float(v), self.unit(n))
                for n, v in zip(self.parameter_names, self.defaults, strict=True)
            ),
            parameter_note=f"the values are the defaults of the description ({self.source}).",
            angles_note=f"Joint coordinates {', '.join(self.record.coordinates)}"
            " (rad; each chain's angles absolute, counter-clockwise from +x, or relative to the "
            "previous link, as its description says); theta = ("
            + ", ".join(self.record.coordinates[i] for i in self.record.active_index)
            + ") are the actuated ones.",
            example_theta=self.example_theta(),
            example_dtheta=(0.3,) * self.n,
            dynamics_command=f"fivebar-smc dynamics --mechanism {flag}",
        )

    def functions_key(self) -> str:
        """Cache key of the generated functions: the description, the sources, the versions
        (computed once per mechanism in a process: runs key their loops by it)."""
        return self._functions_key

    @functools.cached_property
    def _functions_key(self) -> str:
        if self._five_bar_closed_form:
            return five_bar_functions_key()
        return hash_key({"what": "mechanism functions", "text": self.text,
                         "report_data": REPORT_DATA_FORMAT, **derivation_versions()},
                        MECHANISM_SOURCES)  # fmt: skip

    def functions_entry(self, force: bool = False) -> tuple[Path, bool]:
        """The cache folder of the generated functions and report data, and whether this call
        built it."""
        if self._five_bar_closed_form:
            return functions_entry(force)

        def build(folder: Path) -> None:
            # Imported here: deriving needs sympy, loading what it built does not.
            from fivebar_smc.derivation.description import parse_description
            from fivebar_smc.derivation.report_data import derivation_report_data

            from .mechanism_functions import mechanism_functions

            description = parse_description(self.text, self.source)  # a fresh linkage to derive
            for name, fn in mechanism_functions(description).items():
                fn.save(str(folder / f"{name}.casadi"))
            # With what its report says of the description, so that a warm report parses none.
            data = {**derivation_report_data(description.linkage), "summary": description.summary,
                    "branches": list(description.branches), "solver": description.solver}  # fmt: skip
            (folder / "report_data.json").write_text(json.dumps(data, indent=1))

        return cached_build(f"mechanism-{self.name}", self.functions_key(), build, force=force)

    def function_names(self) -> tuple[str, ...]:
        """The names of the generated functions (``ik`` only where the task space is square)."""
        return tuple(mechanism_signatures(self.record))

    def functions(self, force: bool = False) -> dict[str, ca.Function]:
        """The generated functions (:func:`~fivebar_smc.toolbox.dynamics.signatures.mechanism_signatures`),
        loaded from the cache, built there first if needed.

        Parameters
        ----------
        force : bool
            Re-derive even if the cache holds a valid entry.
        """
        if self._five_bar_closed_form:
            return load_functions(force)
        key = (self.functions_key(), force)
        if key not in _LOADED:
            entry, _ = self.functions_entry(force)
            _LOADED[key] = {n: ca.Function.load(str(entry / f"{n}.casadi"))
                            for n in self.function_names()}  # fmt: skip
        return _LOADED[key]


_LOADED = memo("generated functions of described mechanisms", 16)
_VALUES = memo("checked parameter vectors", 256)
_PARSED = memo("parsed mechanism descriptions", 32)


def load_mechanism(name_or_path: str | Path) -> Mechanism:
    """A built-in mechanism by name, or a description file by path (ending in ``.toml``).

    Parameters
    ----------
    name_or_path : str or Path
        One of ``five-bar``, ``two-link-arm``, ``three-link-arm``, ``four-bar``, or a
        ``.toml`` description (``docs/mechanisms.md``).

    Returns
    -------
    Mechanism

    Raises
    ------
    InputError
        Not a built-in name, a file that cannot be read, or a description that names an
        unknown key or an invalid value (the message names the key).
    """
    try:
        text, source = description_text(name_or_path)
    except DescriptionError as exc:
        raise InputError(str(exc)) from None
    return mechanism_from_text(text, source)


def mechanism_from_text(text: str, source: str) -> Mechanism:
    """The mechanism a description's TOML ``text`` describes (e.g. the text a run's record
    holds), parsed as data.

    Parameters
    ----------
    text : str
        The description.
    source : str
        Where it came from, for messages (a path, ``"built-in NAME"``, a record).

    Raises
    ------
    InputError
        A description that names an unknown key or an invalid value (naming the key).
    """
    # Read once per text: even a cached record costs more than the rest of a run's setup.
    if (text, source) not in _PARSED:
        try:
            _PARSED[(text, source)] = Mechanism(mechanism_record_of(text, source), text, source)
        except DescriptionError as exc:
            raise InputError(str(exc)) from None
    return _PARSED[(text, source)]


def mechanism_record_of(text: str, source: str) -> MechanismRecord:
    """The record of the description ``text``: read from the cache, or parsed (sympy) and
    stored there first.

    Only a description that parses is stored, so a text read back was checked when it was
    stored, by the same parser (its sources are in the key); ``source`` names the text in
    a refusal.

    Raises
    ------
    DescriptionError
        A description the parser refuses (naming the key).
    """
    key = hash_key({"what": "mechanism record", "text": text, "format": RECORD_FORMAT,
                    **derivation_versions()}, RECORD_SOURCES)  # fmt: skip

    def build(folder: Path) -> None:
        from fivebar_smc.derivation.description import parse_description  # imports sympy

        from .mechanism_functions import mechanism_record

        record = mechanism_record(parse_description(text, source))
        (folder / "record.json").write_text(json.dumps(record.to_json()))

    entry, _ = cached_build("description-record", key, build)
    return MechanismRecord.from_json(json.loads((entry / "record.json").read_text()))


#: The names of the built-in mechanisms (their descriptions ship with the package).
BUILTIN_MECHANISMS = builtin_mechanisms()
