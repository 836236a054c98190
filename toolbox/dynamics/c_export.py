"""Export the generated functions as C source: the files, their header, an example and a README.

The C is written by CasADi's code generator: never edit it by hand, re-export.
Every symbol the export defines with external linkage starts with :data:`PREFIX`
(the functions, their ``_work``/``_incref``/... companions and CasADi's helpers),
so that the object links beside any other code, CasADi-generated or not.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from itertools import groupby
from pathlib import Path

import casadi as ca

from ..codegen.dense import dense_outputs
from ..storage.atomic import publish_folder
from ..storage.outputs import write_generated_c
from .parameters import FiveBarParameters
from .signatures import SIGNATURES

BASENAME = "fivebar_dynamics"

#: Prefix of every external symbol of the C export: ``fivebar_M_a``, ``fivebar_M_a_work`` ...
PREFIX = "fivebar_"


def c_name(text: str) -> str:
    """``text`` as a name C and CasADi's code generator accept (a letter first, then letters,
    digits and single underscores): each run of other characters as one ``_``, none at either
    end, and ``m`` in front of a leading digit (``"2r-arm.v2"`` -> ``"m2r_arm_v2"``; ``"arm-"``
    -> ``"arm"``). Names that differ only in those characters give the same name."""
    stem = re.sub(r"[^0-9A-Za-z]+", "_", text).strip("_")
    return stem if stem[:1].isalpha() else "m" + stem


#: Configuration of the README's C example: actuated angles (rad) and rates (rad/s).
EXAMPLE_THETA = (1.9, 1.2)
EXAMPLE_DTHETA = (0.3, -0.7)


def _unit(name: str) -> str:
    if name.startswith("Iz"):
        return "kg m^2"
    return "kg" if name.startswith("m") else "m"


def _c_number(x: float) -> str:
    # repr is the shortest text that reads back as the same double, in C as in Python.
    return repr(float(x))


@dataclass(frozen=True)
class CTarget:
    """What a C export describes: its file names, symbols, functions and parameters.

    Attributes
    ----------
    basename : str
        ``BASENAME.c`` and ``BASENAME.h``.
    prefix : str
        Prefix of every external symbol.
    title : str
        Whose dynamics the code is (``"the five-bar"``).
    signatures : dict of str -> (str, str, str)
        name -> (inputs, outputs, meaning) of every exported function.
    parameters : tuple of (str, float, str)
        ``p``'s entries: name, default value, unit.
    parameter_note : str
        What the README says about the parameters.
    angles_note : str
        What the README says about the joint coordinates.
    example_theta, example_dtheta : tuple of float
        The README example's configuration (rad, rad/s).
    dynamics_command : str
        The ``fivebar-smc dynamics`` call that prints the example's M and C.
    """

    basename: str
    prefix: str
    title: str
    signatures: dict[str, tuple[str, str, str]]
    parameters: tuple[tuple[str, float, str], ...]
    parameter_note: str
    angles_note: str
    example_theta: tuple[float, ...]
    example_dtheta: tuple[float, ...]
    dynamics_command: str = "fivebar-smc dynamics"


def five_bar_target() -> CTarget:
    """The five-bar's export: ``fivebar_dynamics.c``, symbols ``fivebar_*``, Table 1."""
    return CTarget(
        basename=BASENAME,
        prefix=PREFIX,
        title="the five-bar",
        signatures=SIGNATURES,
        parameters=tuple((n, float(v), _unit(n)) for n, v in FiveBarParameters().as_dict().items()),
        parameter_note="the values are the paper's Table 1 (`FiveBarParameters()`). Link ij is "
        "link j of arm i: 11 and 21 the proximal links, 12 and 22 the distal ones; r is the "
        "centre of mass's distance from the link's proximal joint, Iz the inertia about the "
        "centre of mass.",
        angles_note="Angles are absolute, rad, counter-clockwise from +x; theta = (theta11, "
        "theta21) are the actuated base joints.",
        example_theta=EXAMPLE_THETA,
        example_dtheta=EXAMPLE_DTHETA,
    )


def _c_example(target: CTarget) -> str:
    """``example.c``: M_a and C_a at the target's example configuration."""
    prefix, n = target.prefix, len(target.example_theta)
    m, c = f"{prefix}M_a", f"{prefix}C_a"
    names = [name for name, _, _ in target.parameters]
    values = {name: value for name, value, _ in target.parameters}
    units = {name: unit for name, _, unit in target.parameters}
    groups = [list(g) for _, g in groupby(names, key=lambda x: (x.rstrip("0123456789_"), units[x]))]
    cells = [", ".join(_c_number(values[x]) for x in g) for g in groups]
    width = max((len(cell) for cell in cells), default=0) + 1  # a mechanism may have no parameters
    rows = []
    for k, (g, cell) in enumerate(zip(groups, cells, strict=True)):
        cell += "," if k < len(groups) - 1 else ""
        rows.append(f"  {cell:<{width}}  /* {', '.join(g)} ({units[g[0]]}) */")
    theta = ", ".join(_c_number(v) for v in target.example_theta)
    dtheta = ", ".join(_c_number(v) for v in target.example_dtheta)
    entry = ", ".join("%.17g" for _ in range(n))
    matrix = ", ".join(f"[{entry}]" for _ in range(n))

    def rows_of(name: str) -> str:  # column-major storage, printed row by row
        cells = ", ".join(f"{name}[{j * n + i}]" for i in range(n) for j in range(n))
        return cells

    return "\n".join(
        [
            f"/* example.c: M_a and C_a of {target.title} at one configuration.",
            f" * Build: cc -O2 example.c {target.basename}.c -o example -lm */",
            "#include <stdio.h>",
            "#include <stdlib.h>",
            f'#include "{target.basename}.h"',
            "",
            f"/* p[{len(names)}]: in the order of the table above */",
            f"static const casadi_real p[{len(names)}] = {{",
            *rows,
            "};",
            "",
            "static casadi_int max_int(casadi_int a, casadi_int b) { return a > b ? a : b; }",
            "",
            "int main(void) {",
            f"  const casadi_real theta[{n}] = {{{theta}}};  /* rad */",
            f"  const casadi_real dtheta[{n}] = {{{dtheta}}};  /* rad/s */",
            f"  casadi_real M[{n * n}], C[{n * n}];  /* {n}x{n}, column-major */",
            "  casadi_int n_arg, n_res, n_iw, n_w, a, r, i, w;",
            "  const casadi_real** arg;",
            "  casadi_real** res;",
            "  casadi_int* iw;",
            "  casadi_real* work;",
            "  int mem, flag;",
            "",
            "  /* Work arrays large enough for both functions: arg and res need sz_arg and",
            "     sz_res entries (not only n_in and n_out), the functions use the rest. */",
            f"  {m}_work(&n_arg, &n_res, &n_iw, &n_w);",
            f"  {c}_work(&a, &r, &i, &w);",
            "  n_arg = max_int(n_arg, a);",
            "  n_res = max_int(n_res, r);",
            "  n_iw = max_int(n_iw, i);",
            "  n_w = max_int(n_w, w);",
            "  arg = malloc((size_t)(n_arg + 1) * sizeof *arg);",
            "  res = malloc((size_t)(n_res + 1) * sizeof *res);",
            "  iw = malloc((size_t)(n_iw + 1) * sizeof *iw);",
            "  work = malloc((size_t)(n_w + 1) * sizeof *work);",
            "  if (!arg || !res || !iw || !work) return 1;",
            "",
            "  /* M = M_a(theta, p) */",
            f"  {m}_incref();",
            f"  mem = {m}_checkout();",
            "  arg[0] = theta;",
            "  arg[1] = p;",
            "  res[0] = M;",
            f"  flag = {m}(arg, res, iw, work, mem);",
            f"  {m}_release(mem);",
            f"  {m}_decref();",
            "  if (flag) return 1;",
            "",
            "  /* C = C_a(theta, dtheta, p) */",
            f"  {c}_incref();",
            f"  mem = {c}_checkout();",
            "  arg[0] = theta;",
            "  arg[1] = dtheta;",
            "  arg[2] = p;",
            "  res[0] = C;",
            f"  flag = {c}(arg, res, iw, work, mem);",
            f"  {c}_release(mem);",
            f"  {c}_decref();",
            "  if (flag) return 1;",
            "",
            "  /* Row by row, as `fivebar-smc dynamics --json` prints them */",
            f'  printf("M_a = [{matrix}]\\n", {rows_of("M")});',
            f'  printf("C_a = [{matrix}]\\n", {rows_of("C")});',
            "  free(arg);",
            "  free(res);",
            "  free(iw);",
            "  free(work);",
            "  return 0;",
            "}",
        ]
    )


def _readme(functions: dict[str, ca.Function], target: CTarget) -> str:
    prefix, basename = target.prefix, target.basename
    theta = ",".join(_c_number(v) for v in target.example_theta)
    dtheta = ",".join(_c_number(v) for v in target.example_dtheta)
    lines = [
        f"# {basename}: C code of {target.title}'s dynamics",
        "",
        "Generated by `fivebar-smc export` with CasADi "
        f"{ca.__version__}; do not edit, export again.",
        "",
        f"Files: `{basename}.c`, `{basename}.h`. Build: "
        f"`cc -O2 -fPIC -shared {basename}.c -o lib{basename}.so -lm`, or compile "
        f"`{basename}.c` with your own sources.",
        "",
        f"Every symbol the source defines with external linkage starts with `{prefix}`: the "
        f"functions `{prefix}NAME`, their companions `{prefix}NAME_work`, `_incref`, "
        "`_checkout`... and CasADi's helpers, so it links beside other (CasADi-generated) code.",
        "",
        f"Every function has CasADi's C calling convention: `int {prefix}NAME(const casadi_real** "
        "arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)`, with work sizes from "
        f"`{prefix}NAME_work` (`arg` and `res` need that many entries, more than the inputs and "
        "outputs). It returns 0 on success. Matrices are column-major. From Python: "
        f'`casadi.external("{prefix}NAME", lib)`.',
        "",
        target.angles_note,
        "",
        "## Functions",
        "",
        "| function | inputs | outputs | meaning |",
        "|---|---|---|---|",
    ]
    for name in functions:
        ins, outs, meaning = target.signatures[name]
        lines.append(f"| `{prefix}{name}` | {ins} | {outs} | {meaning} |")
    lines += [
        "",
        f"## Parameters p[{len(target.parameters)}]",
        "",
        f"Every function takes p last, in this order; {target.parameter_note}",
        "",
        "| index | name | value | unit |",
        "|---|---|---|---|",
    ]
    for i, (name, value, unit) in enumerate(target.parameters):
        lines.append(f"| {i} | {name} | {_c_number(value)} | {unit} |")
    lines += [
        "",
        "## Example",
        "",
        "M_a and C_a at one configuration, through the generated API with its work arrays. "
        f"Save as `example.c` beside `{basename}.c`, then "
        f"`cc -O2 example.c {basename}.c -o example -lm && ./example`; it prints what "
        f"`{target.dynamics_command} --theta {theta} --dtheta {dtheta} --json` gives as M and C.",
        "",
        "```c",
        _c_example(target),
        "```",
    ]
    return "\n".join(lines) + "\n"


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under the name ``name``, the same algorithm, every output dense (the C fills
    the whole array the README gives: :func:`~fivebar_smc.toolbox.codegen.dense.dense_outputs`)."""
    return dense_outputs(fn, name)


def write_c(
    functions: dict[str, ca.Function],
    folder: Path,
    *,
    prefix: str = "",
    target: CTarget | None = None,
) -> Path:
    """Write ``BASENAME.c``/``.h`` and ``README.md`` into an existing ``folder``.

    Parameters
    ----------
    functions : dict of str -> casadi.Function
        The functions, keyed by their names in
        :data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES`.
    folder : Path
        An existing folder.
    prefix : str
        Prepended to every function's name in C: ``prefix + "M_a"``, loaded by
        ``casadi.external(prefix + "M_a", lib)``. CasADi's helpers (``casadi_sq``,
        ``casadi_version`` ...) become ``prefix + "sq"`` ..., or ``fivebar_dynamics_sq``
        ... for the empty prefix, the functions' own names (what
        :func:`~fivebar_smc.toolbox.dynamics.checks.compiled_functions` loads).
        :func:`export_c` uses :data:`PREFIX`.
    target : CTarget, optional
        File names, signatures and parameters the README describes (default: the
        five-bar's, :func:`five_bar_target`); its prefix is replaced by ``prefix``.

    Returns
    -------
    Path
        The C source file.
    """
    target = replace(target or five_bar_target(), prefix=prefix)
    opts: dict[str, object] = {"with_header": True}
    if prefix:
        opts["prefix"] = prefix.removesuffix("_")  # CasADi adds the "_" itself
    gen = ca.CodeGenerator(f"{target.basename}.c", opts)
    for name, fn in functions.items():
        gen.add(_renamed(fn, prefix + name))
    write_generated_c(gen.generate, folder, "export")
    (folder / "README.md").write_text(_readme(functions, target))
    return folder / f"{target.basename}.c"


def export_c(
    functions: dict[str, ca.Function], out: Path, target: CTarget | None = None
) -> list[Path]:
    """Write the C export into ``out``, atomically: an interrupted export leaves the old one.

    Every symbol of the C source with external linkage starts with ``fivebar_``
    (:data:`PREFIX`): ``fivebar_M_a``, ``fivebar_M_a_work`` ... The README lists the
    signatures, the values of ``p`` (Table 1) and a complete C example.

    Parameters
    ----------
    functions : dict of str -> casadi.Function
        The generated functions to export, keyed by their names in
        :data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES` (e.g. from
        :func:`~fivebar_smc.toolbox.dynamics.model.load_functions`).
    out : Path
        Destination folder for ``fivebar_dynamics.c``, ``fivebar_dynamics.h`` and
        ``README.md`` (the target's names); its parent is created if needed, and in an
        existing ``out`` each of these replaces its namesake, the other files left alone.
    target : CTarget, optional
        What is exported (default: the five-bar, :func:`five_bar_target`).

    Returns
    -------
    list of Path
        The files written, sorted (not the others ``out`` holds).

    Raises
    ------
    InputError
        ``out`` exists and is not a folder, or cannot be written.
    """
    target = target or five_bar_target()
    return publish_folder(
        out, lambda tmp: write_c(functions, tmp, prefix=target.prefix, target=target)
    )
