"""``fivebar-smc derive``: the derivation report, ``reports/derivation.md``.

The equations come from the cached derivation (``report_data.json``), the check
figures from a second cache entry keyed by the functions, the checking code,
the parameters and the versions of MuJoCo and the C compiler, so a warm run
recomputes nothing.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from ..codegen.toolchain import c_compiler
from ..dynamics.checks import run_all, verdicts
from ..dynamics.mechanism import load_mechanism
from ..dynamics.model import (
    SINGULARITY_TOLERANCE,
    functions_entry,
    functions_key,
    load_functions,
)
from ..dynamics.parameters import FiveBarParameters
from ..storage.atomic import writable_folder
from ..storage.cache import cached_build, hash_key, is_cached
from ..storage.provenance import package_version, regenerate_command, stamp, write_report
from .mechanism_report import derive_mechanism, made_note
from .mechanism_report import is_derived as mechanism_is_derived
from .progress import ProgressFn, no_progress

_DYNAMICS = Path(__file__).resolve().parent.parent / "dynamics"
CHECK_SOURCES = (_DYNAMICS / "checks.py", _DYNAMICS / "mujoco_model.py", _DYNAMICS / "c_export.py")


def _checks_key() -> str:
    cc = c_compiler()
    return hash_key(
        {
            "what": "five-bar checks",
            "functions": functions_key(),
            "params": FiveBarParameters().as_dict(),
            "mujoco": package_version("mujoco"),
            "cc": shutil.which(cc) if cc else None,
        },
        CHECK_SOURCES,
    )


def checks_entry(force: bool = False) -> tuple[Path, bool]:
    """Cache folder of the check figures (``checks.json``), and whether this call built it."""

    def build(folder: Path) -> None:

        (folder / "checks.json").write_text(json.dumps(run_all(load_functions()), indent=1))

    return cached_build("five-bar-checks", _checks_key(), build, force=force)


def is_derived(mechanism: str | None = None) -> bool:
    """Whether the generated functions and the check figures of the five-bar (or of
    ``mechanism``) are both in the cache."""
    if mechanism is not None and load_mechanism(mechanism).implementation.report == "mechanism":
        return mechanism_is_derived(load_mechanism(mechanism))
    return is_cached("five-bar", functions_key()) and is_cached("five-bar-checks", _checks_key())


def _checks_table(checks: dict) -> list[str]:
    out = ["| check | measured | required | verdict |", "|---|---|---|---|"]
    for v in verdicts(checks):
        verdict = "not run" if v.passed is None else ("pass" if v.passed else "**FAIL**")
        out.append(f"| {v.description} | {v.measured} | {v.required} | {verdict} |")
    return out


def _cse_block(block: dict) -> list[str]:
    lines = ["$$", r"\begin{aligned}"]
    lines += [f"{sym} &= {expr} \\\\" for sym, expr in block["shared"]]
    lines += [f"{name} &= {expr} \\\\" for name, expr in block["entries"]]
    lines += [r"\end{aligned}", "$$"]
    return lines


def render(data: dict, checks: dict, provenance: str, out: Path = Path("reports")) -> str:
    """The Markdown of the derivation report (``out``: its folder, ``derive --out``)."""
    params = FiveBarParameters().as_dict()
    lines = [
        "# Five-bar dynamics: symbolic derivation and checks",
        "",
        f"{provenance} Regenerate with `{regenerate_command('derive', out=out)}` "
        "(`--force` re-derives). Equations: `derivation/` (sympy); numbers: `toolbox/dynamics/checks.py`.",
        "",
        "## 1. Coordinates",
        "",
        "Planar five-bar in the horizontal plane (no gravity), x right, y up; base joints "
        "A1 = (0, 0), A2 = (l0, 0). Absolute link angles, counter-clockwise from +x:",
        "",
        f"$$q = {data['coordinates']}^T, \\qquad \\theta_a = {data['actuated']}^T \\text{{ (actuated)}}, "
        f"\\qquad {data['passive']}^T \\text{{ (passive)}}.$$",
        "",
        "Each link's centre of mass lies on its axis at distance r from its proximal joint; "
        "Iz is its inertia about the centre of mass. Centre-of-mass positions:",
        "",
    ]
    lines += [f"$$c_{{{name}}} = {pos}$$" for name, pos in data["com_positions"]]
    lines += [
        "",
        "## 2. Lagrangian and mass matrix of the open chains",
        "",
        "$$L = T = \\tfrac12 \\dot q^T M(q)\\, \\dot q = " + data["lagrangian"] + "$$",
        "",
        "$$M(q) = \\frac{\\partial^2 L}{\\partial \\dot q^2} = " + data["M"] + "$$",
        "",
        "C(q, q̇) is formed from the Christoffel symbols of M, "
        r"$C_{kj} = \sum_i \tfrac12 (\partial_{q_i} M_{kj} + \partial_{q_j} M_{ki} - \partial_{q_k} M_{ij})\,\dot q_i$, "
        "so that Ṁ − 2C is skew-symmetric.",
        "",
        "## 3. Loop closure",
        "",
        "The tips of the two chains meet at the end-effector P:",
        "",
        "$$\\varphi(q) = B_1 + l_{12} e(\\theta_{12}) - B_2 - l_{22} e(\\theta_{22}) = "
        + data["phi"]
        + " = 0$$",
        "",
        "$$\\Phi_q = \\frac{\\partial \\varphi}{\\partial q} = " + data["Phi_q"] + "$$",
        "",
        "From Φ_q q̇ = 0, the passive rows of W = ∂q/∂θa are −Φ_p⁻¹Φ_a:",
        "",
        "$$W_{\\text{passive}} = " + data["W_passive"] + "$$",
        "",
        "W's denominator vanishes when the distal links align (type-2 singularity); Ẇ = Σᵢ ∂W/∂qᵢ q̇ᵢ "
        f"with q̇ = Wθ̇a ({data['W_dot_operations']} operations before cse).",
        "",
        "## 4. Reduced dynamics on the actuated joints",
        "",
        "$$M_a = W^T M W, \\qquad C_a = W^T (M \\dot W + C W), \\qquad M_a \\ddot\\theta_a + C_a \\dot\\theta_a = \\tau_a$$",
        "",
        f"M_a through common subexpressions ({data['M_a']['operations']} operations before cse):",
        "",
        *_cse_block(data["M_a"]),
        "",
        f"C_a through common subexpressions ({data['C_a']['operations']} operations before cse):",
        "",
        *_cse_block(data["C_a"]),
        "",
        "## 5. Checks",
        "",
        "Random states: the end-effector uniform in a disc of radius 5 cm about the paper's "
        "circle centre (0.066, 0.17) m, rates uniform in [−5, 5] rad/s, torques in [−2, 2] N m. "
        f"Configurations with a singularity measure below {SINGULARITY_TOLERANCE} are refused "
        "everywhere in the toolbox.",
        "",
        *_checks_table(checks),
        "",
        "MuJoCo's equality constraints are soft (a regularised solve with impedance ≤ 0.9999), "
        "so plain `mj_forward` can only approximate the rigid loop; the exact solve of the KKT "
        "system from MuJoCo's own terms isolates that softness from any difference in the model.",
        "",
        "## 6. Parameters (Table 1, true plant)",
        "",
        "| " + " | ".join(params) + " |",
        "|" + "---|" * len(params),
        "| " + " | ".join(f"{v:g}" for v in params.values()) + " |",
        "",
    ]
    return "\n".join(lines)


def derive(
    out: Path = Path("reports"),
    force: bool = False,
    *,
    progress: ProgressFn = no_progress,
    mechanism: str | None = None,
) -> dict[str, object]:
    """Derive (or load), run (or load) the checks and write the derivation report.

    Parameters
    ----------
    out : Path
        Folder of ``derivation.md`` (the five-bar without ``mechanism``), or of
        ``mechanisms/NAME.md``.
    force : bool
        Re-derive and re-check, ignoring the cache.
    progress : callable (k, n, what), optional
        Called as each of the three stages starts.
    mechanism : str, optional
        A built-in mechanism's name or a description ``FILE.toml``
        (:func:`~fivebar_smc.toolbox.dynamics.mechanism.load_mechanism`).

    Raises
    ------
    InputError
        ``out`` cannot be written, or ``mechanism`` is not a valid description (found before
        anything is computed).

    Returns
    -------
    dict
        ``path``, ``written`` (False: unchanged but for its stamp, not rewritten), ``seconds``,
        ``functions_built``, ``checks_built``, ``checks``,
        ``failed_checks``, ``not_run_checks`` (names) and ``passed_checks`` (a count).
    """
    if mechanism is not None:
        described = load_mechanism(mechanism)
        path = Path(out) / "mechanisms" / f"{described.name}.md"
        writable_folder(path)
        if described.implementation.report == "mechanism":  # else the paper's derivation
            return derive_mechanism(described, path, force, progress=progress)
    else:
        path = Path(out) / "derivation.md"
        writable_folder(path)
    start = time.perf_counter()
    progress(1, 3, "generated functions (sympy derivation, ~5 s, unless cached)")
    fentry, fbuilt = functions_entry(force)
    progress(2, 3, "checks (~5 s, unless cached)")
    centry, cbuilt = checks_entry(force)
    progress(3, 3, f"writing {path}")
    data = json.loads((fentry / "report_data.json").read_text())
    checks = json.loads((centry / "checks.json").read_text())
    seconds = time.perf_counter() - start
    note = made_note(fbuilt, cbuilt)
    written = write_report(path, render(data, checks, stamp(seconds, note), out=Path(path).parent))
    judged = verdicts(checks)
    failed = [v.name for v in judged if v.passed is False]
    not_run = [v.name for v in judged if v.passed is None]
    return {"path": str(path), "written": written, "seconds": seconds, "functions_built": fbuilt,
            "checks_built": cbuilt, "checks": checks, "failed_checks": failed,
            "not_run_checks": not_run, "passed_checks": len(judged) - len(failed) - len(not_run)}  # fmt: skip
