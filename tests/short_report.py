"""The short report the report's tests share: built once per test session (``tests/conftest.py``'s
``short_report`` fixture). Importable as ``short_report``, as ``cli_runs`` is.

It is the whole report (every section, every controller) on the shortest horizon its
verdicts accept, :data:`~fivebar_smc.toolbox.app.reproduction.claims.MIN_DURATION_S`, into a
folder that already holds a user's own files, with every figure it drew and every progress
call recorded.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

#: Every figure function of the report.
FIGURE_FUNCTIONS = ("paths", "ee_errors", "controls", "adaptive_gains", "spectra", "lyapunov",
                    "chattering_bars", "reversal_zoom", "robustness_map", "real_robot",
                    "long_horizons")  # fmt: skip


class ShortReport(NamedTuple):
    """The built report: its folder, its horizon (s), ``build_report``'s result, the figures
    drawn (by figure function) and the progress calls ``(k, n, what)``."""

    out: Path
    duration: float
    result: dict
    drawn: dict
    calls: list[tuple[int, int, str]]


def build_short_report(out: Path) -> ShortReport:
    """Build the short report into ``out`` (created), beside a user's own files.

    Parameters
    ----------
    out : Path
        The report's folder; must not exist yet.
    """
    import pytest

    from fivebar_smc.toolbox.app import figures as report_figures
    from fivebar_smc.toolbox.app.reproduction import build_report, claims

    # A user's own files in the output folder and in its figures/: the report keeps them.
    (out / "figures").mkdir(parents=True)
    (out / "thesis.tex").write_text("my thesis")
    (out / "figures" / "my_sketch.png").write_bytes(b"mine")
    drawn: dict[str, list] = {}
    calls: list[tuple[int, int, str]] = []

    def recording(name, fn):
        def wrapper(*args, **kwargs):
            fig = fn(*args, **kwargs)
            drawn.setdefault(name, []).append(fig)
            return fig

        return wrapper

    with pytest.MonkeyPatch.context() as mp:
        for name in FIGURE_FUNCTIONS:
            mp.setattr(report_figures, name, recording(name, getattr(report_figures, name)))
        result = build_report(
            out,
            duration=claims.MIN_DURATION_S,
            progress=lambda k, n, what: calls.append((k, n, what)),
        )
    return ShortReport(out, claims.MIN_DURATION_S, result, drawn, calls)
