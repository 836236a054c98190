"""``fivebar-smc derive --mechanism NAME|FILE.toml``: a described mechanism's derivation report,
``reports/mechanisms/NAME.md`` (DESIGN §15).

Like the five-bar's (:mod:`~fivebar_smc.toolbox.app.derivation_report`): the equations come
from the cached derivation, the check figures from a second cache entry keyed by the
functions, the checking code and the versions of MuJoCo and the C compiler.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from ..codegen.toolchain import c_compiler
from ..dynamics.mechanism import Mechanism
from ..dynamics.mechanism_checks import run_all, verdicts
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..storage.cache import cached_build, hash_key, is_cached
from ..storage.provenance import package_version, regenerate_command, stamp, write_report
from .progress import ProgressFn, no_progress

_DYNAMICS = Path(__file__).resolve().parent.parent / "dynamics"
CHECK_SOURCES = (_DYNAMICS / "checks.py", _DYNAMICS / "mechanism_checks.py",
                 _DYNAMICS / "mujoco_mechanism.py", _DYNAMICS / "c_export.py")  # fmt: skip


def _checks_key(mechanism: Mechanism) -> str:
    cc = c_compiler()
    return hash_key({"what": "mechanism checks", "functions": mechanism.functions_key(),
                     "mujoco": package_version("mujoco"), "cc": shutil.which(cc) if cc else None},
                    CHECK_SOURCES)  # fmt: skip


def checks_entry(mechanism: Mechanism, force: bool = False) -> tuple[Path, bool]:
    """Cache folder of the mechanism's check figures (``checks.json``), and whether this call
    built it."""

    def build(folder: Path) -> None:
        (folder / "checks.json").write_text(json.dumps(run_all(mechanism), indent=1))

    return cached_build(f"mechanism-checks-{mechanism.name}", _checks_key(mechanism), build,
                        force=force)  # fmt: skip


def is_derived(mechanism: Mechanism) -> bool:
    """Whether the mechanism's functions and check figures are both in the cache."""
    return (is_cached(f"mechanism-{mechanism.name}", mechanism.functions_key())
            and is_cached(f"mechanism-checks-{mechanism.name}", _checks_key(mechanism)))  # fmt: skip


def _cse_block(block: dict) -> list[str]:
    lines = ["$$", r"\begin{aligned}"]
    lines += [f"{sym} &= {expr} \\\\" for sym, expr in block["shared"]]
    lines += [f"{name} &= {expr} \\\\" for name, expr in block["entries"]]
    return [*lines, r"\end{aligned}", "$$"]


def _loop_closure(data: dict) -> list[str]:
    """Section 4 of a closed chain: the closure constraint, W's passive rows, how the
    generated functions solve the passive angles."""
    return [
        "## 4. Loop closure",
        "",
        "$$\\varphi(q) = " + data["phi"] + " = 0, \\qquad \\Phi_q = " + data["Phi_q"] + "$$",
        "",
        "From Φ_q q̇ = 0, the passive rows of W = ∂q/∂θa are −Φ_p⁻¹Φ_a:",
        "",
        "$$W_{\\text{passive}} = " + data["W_passive"] + "$$",
        "",
        f"Ẇ = Σᵢ ∂W/∂qᵢ q̇ᵢ with q̇ = Wθ̇a ({data['W_dot_operations']} operations before cse). "
        "The generated functions solve the passive angles "
        + ("in closed form (every closure is a dyad: two circles meet on the "
           f"{'/'.join(data['branches'])} side)." if data["solver"] == "auto" else
           "by Newton's method from the description's seed.")
        + "",
        "",
    ]  # fmt: skip


def _parameters(mechanism: Mechanism, number: int) -> list[str]:
    """The last section, numbered ``number``: every parameter's default, unit and roles."""
    lines = [f"## {number}. Parameters (the description's defaults)", "",
             "| index | name | value | unit | appears in |", "|---|---|---|---|---|"]  # fmt: skip
    roles = mechanism.record.roles
    for i, (name, value) in enumerate(
        zip(mechanism.parameter_names, mechanism.defaults, strict=True)
    ):
        used_in = ", ".join(sorted(roles[name]))
        lines.append(f"| {i} | {name} | {value:.10g} | {mechanism.unit(name)} | {used_in} |")
    return lines


def made_note(derived: bool, checked: bool) -> str:
    """How a derivation report's two stages were made, for its stamp: each afresh or from
    the cache (the words ``derive`` prints)."""
    if derived == checked:
        return "derived and checked afresh" if derived else "from the cache"
    return (
        "derived afresh, checks from the cache"
        if derived
        else "derivation from the cache, checks run afresh"
    )


def render(
    mechanism: Mechanism, data: dict, checks: dict, provenance: str, out: Path = Path("reports")
) -> str:
    """The Markdown of a described mechanism's derivation report (``out``: the folder
    ``derive --out`` was given, whose ``mechanisms/`` holds it)."""
    closed = bool(mechanism.record.closures)
    flag = mechanism.name if mechanism.source.startswith("built-in") else mechanism.source
    again = regenerate_command("derive", "--mechanism", flag, out=out)
    lines = [
        f"# {mechanism.name}: symbolic derivation and checks",
        "",
        f"{data['summary'] + '. ' if data['summary'] else ''}{provenance} Regenerate with "
        f"`{again}` (`--force` re-derives). Equations: "
        "`derivation/` (sympy); numbers: `toolbox/dynamics/mechanism_checks.py`.",
        "",
        "## 1. The description",
        "",
        f"From {mechanism.source} (the format: `docs/mechanisms.md`):",
        "",
        "```toml",
        mechanism.text.rstrip(),
        "```",
        "",
        "## 2. Coordinates",
        "",
        f"$$q = {data['coordinates']}^T, \\qquad \\theta_a = {data['actuated']}^T \\text{{ (actuated)}}"
        + (f", \\qquad {data['passive']}^T \\text{{ (passive)}}" if closed else "") + ".$$",
        "",
        "Centre-of-mass positions:",
        "",
        *[f"$$c_{{{name}}} = {pos}$$" for name, pos in data["com_positions"]],
        "",
        "## 3. Lagrangian",
        "",
        "$$T = \\tfrac12 \\dot q^T M(q)\\, \\dot q = " + data["lagrangian"] + "$$",
        "",
        f"Gravity $g = {data['gravity']}^T$; $V = -\\sum_i m_i\\, g \\cdot c_i = {data['potential']}$; "
        "$L = T - V$.",
        "",
        "$$M(q) = \\frac{\\partial^2 L}{\\partial \\dot q^2} = " + data["M"] + "$$",
        "",
        "C(q, q̇) from the Christoffel symbols of M (so Ṁ − 2C is skew-symmetric), G = ∂V/∂q.",
        "",
    ]  # fmt: skip
    if closed:
        lines += _loop_closure(data)
    n = len(data["M_a"]["entries"])
    lines += [
        f"## {5 if closed else 4}. Reduced dynamics on the actuated joints",
        "",
        "$$M_a = W^T M W, \\quad C_a = W^T (M \\dot W + C W), \\quad G_a = W^T G, \\qquad "
        "M_a \\ddot\\theta_a + C_a \\dot\\theta_a + G_a = \\tau_a$$",
        "",
        f"M_a ({int(n**0.5)}×{int(n**0.5)}) through common subexpressions "
        f"({data['M_a']['operations']} operations before cse):",
        "",
        *_cse_block(data["M_a"]),
        "",
        f"C_a ({data['C_a']['operations']} operations before cse):",
        "",
        *_cse_block(data["C_a"]),
        "",
        f"G_a ({data['G_a']['operations']} operations before cse):",
        "",
        *_cse_block(data["G_a"]),
        "",
        f"## {6 if closed else 5}. Checks",
        "",
        "Random valid states: actuated angles uniform in [−π, π) wherever the loop closes and "
        f"no singularity measure is below {SINGULARITY_TOLERANCE}, rates uniform in [−5, 5] "
        "rad/s, torques in [−2, 2] N m. An independent model (recursive Newton–Euler for serial "
        "arms, a maximal-coordinate constrained model for closed chains) cross-checks every "
        "built-in in `tests/derivation/test_independent_models.py`.",
        "",
        "Each requirement is computed for this mechanism from the quantities compared (their "
        "scale, the conditioning of the closure at the states, the solver's own tolerance): "
        "DESIGN §15, \"Allowances\". ε is the double-precision machine epsilon.",
        "",
        "| check | measured | required | verdict |",
        "|---|---|---|---|",
    ]  # fmt: skip
    judged = verdicts(checks)
    for v in judged:
        verdict = "not run" if v.passed is None else ("pass" if v.passed else "**FAIL**")
        lines.append(f"| {v.description} | {v.measured} | {v.required} | {verdict} |")
    failed = [v for v in judged if v.passed is False]
    if failed:
        lines += ["", "What the failures mean:", ""]
        lines += [f"* `{v.name}`: {v.meaning}." for v in failed]
    lines += ["", *_parameters(mechanism, 7 if closed else 6)]
    return "\n".join([*lines, ""])


def derive_mechanism(
    mechanism: Mechanism, path: Path, force: bool = False, *, progress: ProgressFn = no_progress
) -> dict[str, object]:
    """Derive (or load), check (or load) and write the mechanism's report at ``path``.

    Parameters
    ----------
    mechanism : Mechanism
        A described mechanism other than the built-in five-bar.
    path : Path
        The Markdown file to write (its folder must be writable).
    force : bool
        Re-derive and re-check, ignoring the cache.
    progress : callable (k, n, what), optional
        Called as each of the three stages starts.

    Returns
    -------
    dict
        ``path``, ``written`` (False: unchanged but for its stamp, not rewritten), ``seconds``,
        ``functions_built``, ``checks_built``, ``checks``, ``failed_checks``,
        ``not_run_checks`` (names) and ``passed_checks`` (a count).
    """
    start = time.perf_counter()
    progress(1, 3, f"generated functions of {mechanism.name} (sympy derivation, unless cached)")
    fentry, fbuilt = mechanism.functions_entry(force)
    progress(2, 3, "checks (unless cached)")
    centry, cbuilt = checks_entry(mechanism, force)
    progress(3, 3, f"writing {path}")
    data = json.loads((fentry / "report_data.json").read_text())
    checks = json.loads((centry / "checks.json").read_text())
    seconds = time.perf_counter() - start
    note = made_note(fbuilt, cbuilt)
    text = render(mechanism, data, checks, stamp(seconds, note), out=Path(path).parent.parent)
    written = write_report(path, text)
    judged = verdicts(checks)
    failed = [v.name for v in judged if v.passed is False]
    not_run = [v.name for v in judged if v.passed is None]
    return {"path": str(path), "written": written, "seconds": seconds, "functions_built": fbuilt,
            "checks_built": cbuilt, "checks": checks, "failed_checks": failed,
            "not_run_checks": not_run, "passed_checks": len(judged) - len(failed) - len(not_run)}  # fmt: skip
