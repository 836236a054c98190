"""A planar mechanism described as data (a TOML table), turned into a :class:`PlanarLinkage`.

The description names the mechanism's parameters with numeric defaults, so that
one derivation serves every parameter set; each link's length, centre of mass,
mass and inertia is a number, a parameter's name, or an expression of them
(``"m1 * l1**2 / 12"``). The format, key by key, is documented in
``docs/mechanisms.md``; a short one::

    name = "two-link-arm"
    gravity_m_s2 = [0.0, "-g"]

    [parameters]
    l1 = 0.3
    l2 = 0.25
    r1 = 0.15
    r2 = 0.125
    m1 = 1.0
    m2 = 0.8
    Iz1 = 0.0075
    Iz2 = 0.0041667
    g = 9.81

    [[chains]]
    name = "arm"
    angles = "relative"
    links = [
      { name = "1", length = "l1", com = "r1", mass = "m1", inertia = "Iz1", actuated = true },
      { name = "2", length = "l2", com = "r2", mass = "m2", inertia = "Iz2", actuated = true },
    ]

    [end_effector]
    point = "arm"

Every error is a :class:`DescriptionError` whose message starts with the key it
is about (``chains[0].links[1].mass: ...``). This module reads tables only (no
files, :mod:`fivebar_smc.derivation.description_files`), with the standard library and
sympy.
"""

from __future__ import annotations

import functools
import keyword
import math
import re
import tomllib
from dataclasses import dataclass
from typing import Literal

import sympy as sp

from .description_files import DescriptionError, check_link
from .description_files import description_error as _fail
from .expressions import RESERVED, ExpressionError, not_finite, parse_expression
from .linkage import Chain, Link, PlanarLinkage

#: The keys of each table of a description, and which are required.
TOP_KEYS = ("name", "summary", "gravity_m_s2", "parameters", "chains", "closures",
            "end_effector", "assembly")  # fmt: skip
CHAIN_KEYS = ("name", "base_m", "angles", "links")
#: The most links a description holds, over all its chains: the symbolic derivation's time
#: and memory grow steeply with them (an 8-link serial arm: about 17 s; 40 links had not
#: finished after 300 s at 1.2 GB, measured 2026-12-25).
MAX_LINKS = 12
LINK_KEYS = ("name", "length", "com", "mass", "inertia", "actuated")
CLOSURE_KEYS = ("points", "branch")
END_EFFECTOR_KEYS = ("point", "orientation")
ASSEMBLY_KEYS = ("solver", "passive_seed_rad", "ik_seed_rad")
BRANCHES = ("left", "right")
SOLVERS = ("auto", "newton")
_NAME = re.compile(r"^[A-Za-z0-9_]+$")


@dataclass(frozen=True)
class MechanismDescription:
    """A mechanism read from its description (see the module docstring).

    Attributes
    ----------
    name : str
        The mechanism's name.
    summary : str
        One line about it (may be empty).
    linkage : PlanarLinkage
        Its linkage, not yet derived; ``linkage.parameters`` in the order declared.
    defaults : dict of str -> float
        Every parameter's default value, in the order of ``linkage.parameters``.
    geometry : tuple of str
        Parameters that fix the kinematics (in a link's length, a chain's base or gravity's
        direction is not one: only lengths and bases), which a built loop binds.
    com : tuple of str
        Parameters in a centre-of-mass distance only (what a model's ``r_hat = s r`` scales).
    roles : dict of str -> frozenset of str
        Where each parameter appears: ``"geometry"`` (a length or a base), ``"com"``,
        ``"mass"``, ``"inertia"``, ``"gravity"``.
    end_effector : str or None
        The point whose position is the task space (a chain or link name).
    orientation : bool
        Whether the task space adds the absolute angle of the end-effector's link.
    branches : tuple of str
        Per closure, ``"left"`` or ``"right"``: the side of the directed line from the
        first point's known joint to the second's on which the closing joint lies
        (the assembly mode of a closure solved in closed form).
    solver : {"auto", "newton"}
        ``"auto"``: closed form where every closure is a dyad (each side ends in one
        passive link hanging from a joint the actuated angles place), Newton otherwise.
    passive_seed : tuple of float
        Newton's starting passive angles (rad), one per passive coordinate; empty
        without closures.
    ik_seed : tuple of float
        The numeric inverse kinematics' starting actuated angles (rad).
    texts : dict of str -> str
        Each link field's, base coordinate's and gravity component's text as the file wrote
        it, by key (``chains[0].links[1].com``: ``"0.11"``, not sympy's ``11/100``): what a
        message about the value shows.
    """

    name: str
    summary: str
    linkage: PlanarLinkage
    defaults: dict[str, float]
    geometry: tuple[str, ...]
    com: tuple[str, ...]
    roles: dict[str, frozenset[str]]
    end_effector: str | None
    orientation: bool
    branches: tuple[Literal["left", "right"], ...]
    solver: Literal["auto", "newton"]
    passive_seed: tuple[float, ...]
    ik_seed: tuple[float, ...]
    texts: dict[str, str]

    @functools.cached_property
    def n(self) -> int:
        """Number of actuated joints (degrees of freedom)."""
        return len(self.linkage.actuated)

    @functools.cached_property
    def task_size(self) -> int:
        """Size of the task space: 2 (a point), 3 with the orientation, 0 without an end-effector."""
        if self.end_effector is None:
            return 0
        return 3 if self.orientation else 2


def _check_keys(table: object, allowed: tuple[str, ...], where: str) -> dict:
    if not isinstance(table, dict):
        raise _fail(where or "description", f"needs a table, not {table!r}")
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise _fail(f"{where}.{unknown[0]}" if where else unknown[0],
                    f"unknown key; allowed: {', '.join(allowed)}")  # fmt: skip
    return table


def _name(key: str, value: object) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise _fail(key, f"{value!r}: needs a name of letters, digits and '_'")
    return value


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not _finite(value):
        shown = repr(value) if len(repr(value)) <= 40 else f"{repr(value)[:12]}... (too large)"
        raise _fail(key, f"{shown}: needs a finite number")
    return float(value)


def _finite(value: float | int) -> bool:
    """Finite as a float: an integer too large for one (TOML reads digits as an int) is not."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


class _Values:
    """Reads a link's or base's value: a number, a parameter or an expression of them."""

    def __init__(self, parameters: dict[str, float], positive: set[str]) -> None:
        self.symbols = {
            n: sp.Symbol(n, positive=True) if n in positive else sp.Symbol(n, real=True)
            for n in parameters
        }
        self.defaults = parameters
        self.used: dict[str, set[str]] = {}  # parameter -> roles it appears in
        self.texts: dict[str, str] = {}  # key -> the value as written

    def read(self, key: str, value: object, role: str) -> sp.Expr:
        self.texts[key] = value if isinstance(value, str) else repr(value)
        if isinstance(value, bool):
            raise _fail(key, f"{value!r}: needs a number, a parameter or an expression")
        if isinstance(value, int | float):
            number = _number(key, value)  # finite as a float first (an int may be too large)
            return sp.Integer(int(value)) if number.is_integer() else sp.Float(number)
        if not isinstance(value, str):
            raise _fail(key, f"{value!r}: needs a number, a parameter or an expression")
        try:
            expr = parse_expression(value, self.symbols, rational=True)
        except ExpressionError as exc:
            raise _fail(key, exc.within(value)) from None
        for s in expr.free_symbols:
            self.used.setdefault(s.name, set()).add(role)
        at = expr.subs({self.symbols[n]: v for n, v in self.defaults.items()})
        problem = not_finite(at)
        if problem:  # a value no run could take: refused now, not as a NaN in a run
            raise _fail(key, f"{value!r} {problem} at the defaults (sympy: {at}): needs a "
                        "finite real value")  # fmt: skip
        return expr

    def default(self, expr: sp.Expr) -> float:
        return float(expr.subs({self.symbols[n]: v for n, v in self.defaults.items()}))


def _positive_roles(chains: list) -> set[str]:
    """Parameter names written alone in a length, centre of mass, mass or inertia: physically
    positive, so their symbols carry that assumption."""
    names = set()
    for chain in chains if isinstance(chains, list) else []:
        links = chain.get("links", []) if isinstance(chain, dict) else []
        for link in links if isinstance(links, list) else []:
            if isinstance(link, dict):
                for k in ("length", "com", "mass", "inertia"):
                    if isinstance(link.get(k), str) and _NAME.match(link[k]):
                        names.add(link[k])
    return names


def _link(key: str, table: object, values: _Values) -> tuple[Link, bool]:
    table = _check_keys(table, LINK_KEYS, key)
    for k in ("name", "length", "com", "mass", "inertia"):
        if k not in table:
            raise _fail(f"{key}.{k}", "missing")
    name = _name(f"{key}.name", table["name"])
    roles = {"length": "geometry", "com": "com", "mass": "mass", "inertia": "inertia"}
    fields = {k: values.read(f"{key}.{k}", table[k], role) for k, role in roles.items()}
    check_link(key, {k: values.default(e) for k, e in fields.items()}, table, "at the defaults")
    actuated = table.get("actuated", False)
    if not isinstance(actuated, bool):
        raise _fail(f"{key}.actuated", f"{actuated!r}: needs true or false")
    return Link(name, fields["length"], fields["com"], fields["mass"], fields["inertia"]), actuated


def _chain(key: str, table: object, values: _Values) -> tuple[Chain, list[str]]:
    table = _check_keys(table, CHAIN_KEYS, key)
    if "name" not in table:
        raise _fail(f"{key}.name", "missing")
    name = _name(f"{key}.name", table["name"])
    base = table.get("base_m", [0.0, 0.0])
    if not isinstance(base, list) or len(base) != 2:
        raise _fail(f"{key}.base_m", f"{base!r}: needs [x, y] (m)")
    base_xy = tuple(values.read(f"{key}.base_m[{i}]", v, "geometry") for i, v in enumerate(base))
    angles = table.get("angles", "absolute")
    if angles not in ("absolute", "relative"):
        raise _fail(f"{key}.angles", f"{angles!r}: allowed 'absolute', 'relative'")
    links = table.get("links")
    if not isinstance(links, list) or not links:
        raise _fail(f"{key}.links", "needs a list of one or more link tables")
    built = [_link(f"{key}.links[{i}]", lk, values) for i, lk in enumerate(links)]
    actuated = [lk.name for lk, is_actuated in built if is_actuated]
    return Chain(name, base_xy, tuple(lk for lk, _ in built), angles), actuated


def _default(key: str, value: object, earlier: dict[str, float]) -> float:
    """A parameter's default: a number, or arithmetic of the parameters declared before it
    (``"m2 * l2**2 / 12"``), evaluated now; the parameter stays a symbol of its own."""
    if not isinstance(value, str):
        return _number(key, value)
    names = {n: sp.Symbol(n) for n in earlier}
    try:
        expr = parse_expression(value, names)
    except ExpressionError as exc:
        hint = " (a default may use only the parameters declared before it)"
        raise _fail(
            key, exc.within(value) + (hint if exc.why.startswith("names ") else "")
        ) from None
    number = expr.subs({names[n]: v for n, v in earlier.items()})
    problem = not_finite(number) or (None if number.is_real else "is not a real number")
    if problem:
        raise _fail(key, f"{value!r} {problem} (sympy: {number}): needs a finite real number")
    return float(number)


def _angles(key: str, value: object, size: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != size:
        raise _fail(key, f"{value!r}: needs a list of {size} angles (rad)")
    return tuple(_number(f"{key}[{i}]", v) for i, v in enumerate(value))


def description_from_table(table: dict) -> MechanismDescription:
    """Build a mechanism from its description table (see the module docstring).

    Parameters
    ----------
    table : dict
        The parsed TOML of a description.

    Returns
    -------
    MechanismDescription

    Raises
    ------
    DescriptionError
        A missing, unknown or invalid key, naming it.
    """
    # The keys are read in this order, so that the first error reported stays the same.
    table = _check_keys(table, TOP_KEYS, "")
    name, summary = _identity(table)
    defaults = _parameters(table.get("parameters", {}))
    chains_table = table.get("chains")
    if not isinstance(chains_table, list) or not chains_table:
        raise _fail("chains", "needs a list of one or more chain tables ([[chains]])")
    links = sum(len(c.get("links") or ()) for c in chains_table if isinstance(c, dict))
    if links > MAX_LINKS:  # before sympy: its derivation grows steeply with the links
        raise _fail("chains", f"{links} links: at most {MAX_LINKS} are allowed (sympy's "
                    "derivation grows steeply with them: 8 links take about 17 s, 40 did not "
                    "finish in 300 s)")  # fmt: skip
    values = _Values(defaults, _positive_roles(chains_table))
    chains, actuated = [], []
    for i, c in enumerate(chains_table):
        chain, act = _chain(f"chains[{i}]", c, values)
        chains.append(chain)
        actuated += act
    gravity = _gravity(table.get("gravity_m_s2", [0.0, 0.0]), values)
    closures, branches = _closures(table.get("closures", []))
    unused = [p for p in defaults if p not in values.used]
    if unused:
        raise _fail(f"parameters.{unused[0]}", "declared but used nowhere")
    try:
        linkage = PlanarLinkage(chains, closures=closures, actuated=actuated,
                                parameters=tuple(values.symbols[p] for p in defaults),
                                gravity=gravity)  # fmt: skip
    except ValueError as exc:
        where = "closures" if str(exc).startswith("closure names") else "chains"
        raise _fail(where, str(exc)) from None
    if not actuated:
        raise _fail("chains", "no link is actuated: mark the driven joints with actuated = true")
    point, orientation = _end_effector(table.get("end_effector", {}), linkage)
    solver, passive_seed, ik_seed = _assembly(table.get("assembly", {}), linkage)
    roles = values.used
    return MechanismDescription(
        name=name,
        summary=summary,
        linkage=linkage,
        defaults=defaults,
        geometry=tuple(p for p in defaults if "geometry" in roles[p]),
        com=tuple(p for p in defaults if roles[p] == {"com"}),
        roles={p: frozenset(roles[p]) for p in defaults},
        end_effector=point,
        orientation=orientation,
        branches=tuple(branches),
        solver=solver,
        passive_seed=passive_seed,
        ik_seed=ik_seed,
        texts=values.texts,
    )


def _identity(table: dict) -> tuple[str, str]:
    """The description's ``name`` (required) and ``summary`` (default empty)."""
    if "name" not in table:
        raise _fail("name", "missing")
    name = table["name"]
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise _fail("name", f"{name!r}: needs letters, digits, '-', '_' or '.'")
    summary = table.get("summary", "")
    if not isinstance(summary, str):
        raise _fail("summary", f"{summary!r}: needs a string")
    return name, summary


def _parameters(params: object) -> dict[str, float]:
    """The ``[parameters]`` table: every parameter's default, in the order declared (a default
    may be arithmetic of those before it)."""
    if not isinstance(params, dict):
        raise _fail("parameters", f"{params!r}: needs a table of NAME = default value")
    defaults: dict[str, float] = {}
    for p, v in params.items():
        _name(f"parameters.{p}", p)
        if keyword.iskeyword(p) or p.startswith(("theta", "dtheta")) or p in RESERVED:
            raise _fail(f"parameters.{p}", "reserved name (a Python keyword, a joint "
                        "coordinate's prefix theta/dtheta, or a function or constant of the "
                        f"expressions: {', '.join(sorted(RESERVED))}); choose another")  # fmt: skip
        defaults[p] = _default(f"parameters.{p}", v, defaults)
    return defaults


def _gravity(gravity_value: object, values: _Values) -> tuple[sp.Expr, ...]:
    """``gravity_m_s2``: the acceleration of gravity ``(gx, gy)`` (m/s²), numbers or
    expressions of the parameters."""
    if not isinstance(gravity_value, list) or len(gravity_value) != 2:
        raise _fail("gravity_m_s2", f"{gravity_value!r}: needs [gx, gy] (m/s²)")
    return tuple(values.read(f"gravity_m_s2[{i}]", v, "gravity")
                 for i, v in enumerate(gravity_value))  # fmt: skip


def _closures(closures_table: object) -> tuple[list[tuple[str, ...]], list[str]]:
    """The ``[[closures]]``: each one's two points, and its branch (``"left"`` by default)."""
    closures, branches = [], []
    if not isinstance(closures_table, list):
        raise _fail("closures", "needs a list of closure tables ([[closures]])")
    for i, c in enumerate(closures_table):
        key = f"closures[{i}]"
        c = _check_keys(c, CLOSURE_KEYS, key)
        points = c.get("points")
        if not (
            isinstance(points, list)
            and len(points) == 2
            and all(isinstance(p, str) for p in points)
        ):
            raise _fail(f"{key}.points", f"{points!r}: needs two point names (a chain: its tip; a "
                        "link: its distal end)")  # fmt: skip
        branch = c.get("branch", "left")
        if branch not in BRANCHES:
            raise _fail(f"{key}.branch", f"{branch!r}: allowed {', '.join(map(repr, BRANCHES))}")
        closures.append(tuple(points))
        branches.append(branch)
    return closures, branches


def _end_effector(end_table: object, linkage: PlanarLinkage) -> tuple[str | None, bool]:
    """``[end_effector]``: the task-space point (a chain or link of ``linkage``, or None) and
    whether the task space adds its link's orientation."""
    end = _check_keys(end_table, END_EFFECTOR_KEYS, "end_effector")
    point = end.get("point")
    if point is not None and not (isinstance(point, str) and linkage.has_point(point)):
        raise _fail("end_effector.point", f"{point!r}: not a chain or link name")
    orientation = end.get("orientation", False)
    if not isinstance(orientation, bool):
        raise _fail("end_effector.orientation", f"{orientation!r}: needs true or false")
    if orientation and point is None:
        raise _fail("end_effector.orientation", "needs end_effector.point")
    return point, orientation


def _assembly(
    assembly_table: object, linkage: PlanarLinkage
) -> tuple[str, tuple[float, ...], tuple[float, ...]]:
    """``[assembly]``: the closure solver, Newton's passive seed and the inverse kinematics'
    seed (rad, one per passive and per actuated coordinate of ``linkage``; empty if unset)."""
    assembly = _check_keys(assembly_table, ASSEMBLY_KEYS, "assembly")
    solver = assembly.get("solver", "auto")
    if solver not in SOLVERS:
        raise _fail("assembly.solver", f"{solver!r}: allowed {', '.join(map(repr, SOLVERS))}")
    n_passive = len(linkage.passive_index)
    seed = assembly.get("passive_seed_rad")
    passive_seed = _angles("assembly.passive_seed_rad", seed, n_passive) if seed is not None else ()
    if solver == "newton" and n_passive and not passive_seed:
        raise _fail("assembly.passive_seed_rad", "missing: solver 'newton' starts from it")
    ik = assembly.get("ik_seed_rad")
    ik_seed = _angles("assembly.ik_seed_rad", ik, len(linkage.actuated)) if ik is not None else ()
    return solver, passive_seed, ik_seed


def parse_description(text: str, source: str = "description") -> MechanismDescription:
    """A mechanism from the TOML text of its description.

    Parameters
    ----------
    text : str
        The TOML (see the module docstring and ``docs/mechanisms.md``).
    source : str
        Where it came from, for the messages.

    Raises
    ------
    DescriptionError
        Not valid TOML, or a key :func:`description_from_table` refuses (prefixed by ``source``).
    """
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DescriptionError(f"{source}: not valid TOML ({exc})") from None
    except RecursionError:
        raise DescriptionError(f"{source}: nested too deep to read") from None
    try:
        return description_from_table(table)
    except DescriptionError as exc:
        raise DescriptionError(f"{source}: {exc}") from None
