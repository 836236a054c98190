"""What a run needs to know of a described mechanism, without its algebra (DESIGN §15).

Parsing a description builds sympy expressions (half a second with sympy's import), yet a
run, a sweep, ``dynamics`` and ``export`` on a mechanism whose functions are cached need
only its names and sizes, its parameters' defaults and roles, and the rule its links'
values obey. A :class:`MechanismRecord` holds exactly that, as data: it is made once from
the parsed description
(:func:`~fivebar_smc.toolbox.dynamics.mechanism_functions.mechanism_record`), cached by the
description's text (:attr:`fivebar_smc.toolbox.dynamics.mechanism.Mechanism.record`) and
read back with the standard library, NumPy and CasADi alone.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from fivebar_smc.derivation.description_files import DescriptionError, check_finite, check_link

#: The fields of a link that :attr:`MechanismRecord.link_values` evaluates, in its order.
LINK_FIELDS = ("length", "com", "mass", "inertia")
#: The layout of a stored record; part of its cache key, so a new layout never reads an old one.
RECORD_FORMAT = 2


@dataclass(frozen=True, eq=False)
class MechanismRecord:
    """What a run needs to know of a described mechanism, as data: its names and sizes, its
    parameters' defaults and roles, and its links' rule, without sympy.

    Made from a parsed description by
    :func:`~fivebar_smc.toolbox.dynamics.mechanism_functions.mechanism_record` and cached
    by the description's text; :attr:`fivebar_smc.toolbox.dynamics.mechanism.Mechanism.record`
    is one. Two records are equal when their :meth:`to_json` are (the link function
    compared by its serialization); a record is not hashable (it holds dicts).

    Attributes
    ----------
    name : str
        The mechanism's name.
    defaults : dict of str -> float
        Every parameter's default, in the order of every generated function's ``p``.
    roles : dict of str -> frozenset of str
        Where each parameter appears (``"geometry"``, ``"com"``, ``"mass"``, ``"inertia"``,
        ``"gravity"``), as in :class:`~fivebar_smc.derivation.description.MechanismDescription`.
    geometry : tuple of str
        The parameters that fix the kinematics (lengths, bases).
    com : tuple of str
        The parameters in a centre-of-mass distance only.
    task_size : int
        Size of the end-effector's task space: 2 (a point), 3 (with orientation) or 0.
    coordinates : tuple of str
        The linkage's joint coordinates ``q``, in order.
    active_index, passive_index : tuple of int
        Indices into :attr:`coordinates` of the actuated and the passive joints.
    closures : int
        Number of loop closures.
    ik_seed : tuple of float
        The inverse kinematics' starting actuated angles (rad); empty if the description
        gives none.
    links : tuple of (str, dict of str -> str)
        Each link's key (``chains[i].links[k]``) and its fields' text in the description.
    link_values_data : str
        :attr:`link_values` serialized by CasADi (``Function.serialize``).
    frame : tuple of (str, str)
        The fixed frame's other values: each chain's base coordinate
        (``chains[i].base_m[j]``) and each component of gravity (``gravity_m_s2[j]``), by key,
        with its text in the description.
    frame_values_data : str
        :attr:`frame_values` serialized by CasADi.
    """

    name: str
    defaults: dict[str, float]
    roles: dict[str, frozenset[str]]
    geometry: tuple[str, ...]
    com: tuple[str, ...]
    task_size: int
    coordinates: tuple[str, ...]
    active_index: tuple[int, ...]
    passive_index: tuple[int, ...]
    closures: int
    ik_seed: tuple[float, ...]
    links: tuple[tuple[str, dict[str, str]], ...]
    link_values_data: str
    frame: tuple[tuple[str, str], ...]
    frame_values_data: str

    # The functions are read back at their first use, not with the record: a warm run on a
    # described mechanism reads its record for names and sizes alone, and deserializing them
    # had been what imported CasADi into it.
    @functools.cached_property
    def link_values(self) -> ca.Function:
        """``p`` (n_p,) -> every link's :data:`LINK_FIELDS` at ``p``, shape (4 n_links,)."""
        return ca.Function.deserialize(self.link_values_data)

    @functools.cached_property
    def frame_values(self) -> ca.Function:
        """``p`` (n_p,) -> the values of :attr:`frame` at ``p``, in its order."""
        return ca.Function.deserialize(self.frame_values_data)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MechanismRecord):
            return NotImplemented
        return self.to_json() == other.to_json()

    __hash__ = None  # type: ignore[assignment]  # equal records hold equal dicts

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.active_index)

    def check_values(self, values: Mapping[str, float], where: str) -> None:
        """Refuse parameter ``values`` where a link's length, mass or inertia is not > 0, or
        its centre of mass leaves it, or where a value of the description is not finite (a
        base's coordinate or gravity's component that divides by zero there).

        Parameters
        ----------
        values : mapping of str -> float
            Every parameter of :attr:`defaults` by name (in any order), and no other.
        where : str
            Which values these are, for the message (e.g. ``"at these parameters"``).

        Raises
        ------
        ValueError
            ``values`` misses a parameter or names one the mechanism does not have.
        DescriptionError
            Naming the field (the link's, the base's, gravity's), its text in the description
            and its value.
        """
        if set(values) != set(self.defaults):
            missing, unknown = set(self.defaults) - set(values), set(values) - set(self.defaults)
            raise ValueError(f"check_values needs every parameter of {self.name} by name: "
                             f"missing {sorted(missing)}, unknown {sorted(unknown)}")  # fmt: skip
        p = [float(values[n]) for n in self.defaults]
        at = np.array(self.link_values(p)).reshape(-1, len(LINK_FIELDS))
        for (key, shown), row in zip(self.links, at, strict=True):
            check_link(key, dict(zip(LINK_FIELDS, map(float, row), strict=True)), shown, where)
        frame = np.array(self.frame_values(p)).ravel()
        for (key, shown), value in zip(self.frame, frame, strict=True):
            check_finite(key, float(value), shown, where)

    def first_refused(self, ps: np.ndarray) -> int | None:
        """The index of the first parameter vector of ``ps`` that :meth:`check_values` refuses,
        or None: the same rule, checked on every vector in one mapped call (a sweep's
        thousand draws in a millisecond, where one call each costs 0.1 ms).

        Parameters
        ----------
        ps : ndarray, shape (N, n_p)
            Parameter vectors in the order of :attr:`defaults`.
        """
        ps = np.asarray(ps, dtype=float).reshape(-1, len(self.defaults))
        n = len(ps)
        links = np.array(self.link_values.map(n)(ps.T)).T.reshape(n, -1, len(LINK_FIELDS))
        frame = np.array(self.frame_values.map(n)(ps.T)).T.reshape(n, -1)
        length, com, mass, inertia = np.moveaxis(links, -1, 0)
        with np.errstate(invalid="ignore"):  # NaN compares False: refused, as check_link does
            ok = ((length > 0) & (mass > 0) & (inertia > 0) & (com >= 0) & (com <= length)
                  & np.isfinite(links).all(axis=-1)).all(axis=-1)  # fmt: skip
        ok &= np.isfinite(frame).all(axis=-1)
        bad = np.flatnonzero(~ok)
        return int(bad[0]) if len(bad) else None

    def to_json(self) -> dict:
        """The record as JSON data (:meth:`from_json` reads it back: an equal record)."""
        return {
            "format": RECORD_FORMAT,
            "name": self.name,
            "defaults": [[k, v] for k, v in self.defaults.items()],
            "roles": {k: sorted(v) for k, v in self.roles.items()},
            "geometry": list(self.geometry),
            "com": list(self.com),
            "task_size": self.task_size,
            "coordinates": list(self.coordinates),
            "active_index": list(self.active_index),
            "passive_index": list(self.passive_index),
            "closures": self.closures,
            "ik_seed": list(self.ik_seed),
            "links": [[key, shown] for key, shown in self.links],
            "link_values": self.link_values_data,
            "frame": [[key, shown] for key, shown in self.frame],
            "frame_values": self.frame_values_data,
        }

    @classmethod
    def from_json(cls, data: dict) -> MechanismRecord:
        """The record :meth:`to_json` wrote.

        Raises
        ------
        DescriptionError
            Data of another layout, or a default that is not a finite number.
        """
        if data.get("format") != RECORD_FORMAT:
            raise DescriptionError(f"mechanism record: format {data.get('format')!r}, "
                                   f"expected {RECORD_FORMAT}")  # fmt: skip
        defaults = {str(k): float(v) for k, v in data["defaults"]}
        if not all(math.isfinite(v) for v in defaults.values()):
            raise DescriptionError("mechanism record: a default is not a finite number")
        return cls(
            name=str(data["name"]),
            defaults=defaults,
            roles={str(k): frozenset(v) for k, v in data["roles"].items()},
            geometry=tuple(data["geometry"]),
            com=tuple(data["com"]),
            task_size=int(data["task_size"]),
            coordinates=tuple(data["coordinates"]),
            active_index=tuple(int(i) for i in data["active_index"]),
            passive_index=tuple(int(i) for i in data["passive_index"]),
            closures=int(data["closures"]),
            ik_seed=tuple(float(a) for a in data["ik_seed"]),
            links=tuple((str(key), dict(shown)) for key, shown in data["links"]),
            link_values_data=str(data["link_values"]),
            frame=tuple((str(key), str(shown)) for key, shown in data["frame"]),
            frame_values_data=str(data["frame_values"]),
        )
