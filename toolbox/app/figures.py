"""The figures: one run's overview (:func:`plot_result`), and the reproduction report's,
one function per figure.

The report's take the runs they show (``{(scenario, label): SimulationResult}``) and the
path to write, save the figure there and return it (a
:class:`matplotlib.figure.Figure`). They only read results, and touch no global
matplotlib state: no ``pyplot``, no backend selection (a ``Figure`` saves to PNG
by itself). This is the only place figures are drawn: results and analyses return
data, and nothing below the app imports matplotlib.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from fivebar_smc.analysis.chatter import chattering, power_spectrum

from ..errors import InputError
from ..sim.result import SimulationResult
from ..storage.atomic import writable_folder
from ..storage.outputs import png_software

Runs = dict[tuple[str, str], object]

#: Unit of the sliding variable s of each controller (``SimulationResult.controller``):
#: the IFOTSMC surfaces are at acceleration level, SMC's s = ė + αe at rate level,
#: TSMC's s = e + β⁻¹ė^[α] at angle level.
S_UNITS = {"ifotsmc": "rad/s²", "ifotsmc-model": "rad/s²", "smc": "rad/s", "tsmc": "rad"}


def _save(fig: Figure, path: Path) -> Figure:
    # Its Software text names the report, whose figure it is (storage.outputs): a report
    # replaces only its own figures in figures/.
    fig.savefig(path, dpi=100, metadata=png_software("report"))
    return fig


def _label(label: str, r) -> str:
    return label + (f" (diverged {r.diverged_at_s:.2f} s)" if r.diverged else "")


def _window_text(window: tuple[float, float]) -> str:
    return f"[{window[0]:g}, {window[1]:g}) s"


def plot_result(
    result: SimulationResult,
    path: str | Path | None = None,
    ax: Sequence[Axes] | None = None,
) -> Figure:
    """One run at a glance: joint errors, end-effector path, controls and sliding variables.

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or Path, optional
        Also write the figure there (PNG, 110 dpi; its ``Software`` text names ``simulate``,
        whose ``result.png`` it is).
    ax : sequence of 4 matplotlib Axes, optional
        Draw into these (joint errors, end-effector path, control, sliding
        variable) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on; no global pyplot state is touched.

    Raises
    ------
    InputError
        ``ax`` not of 4 axes, or a ``path`` whose folder cannot be written.
    """
    r = result
    if ax is None:
        fig = Figure(figsize=(11, 7), layout="constrained")
        axes = list(fig.subplots(2, 2).ravel())
    else:
        axes = list(ax)
        if len(axes) != 4:
            raise InputError(f"ax: {len(axes)} axes given; allowed 4")
        fig = axes[0].figure
    title = f"{r.controller}" + (f" ({r.surface})" if r.surface else "") + f" — {r.scenario}"
    if r.diverged:
        title += f" — diverged at {r.diverged_at_s:.3g} s"
    fig.suptitle(title)
    joints = [f"joint {j + 1}" for j in range(r.n)]
    axes[0].semilogy(r.t, np.abs(r.e) + 1e-16, label=joints)
    axes[0].set(xlabel="t (s)", ylabel="|e| (rad)", title="joint errors")
    axes[1].plot(r.P_d[:, 0], r.P_d[:, 1], "k--", label="desired")
    axes[1].plot(r.P[:, 0], r.P[:, 1], label="actual")
    axes[1].set(xlabel="x (m)", ylabel="y (m)", title="end-effector", aspect="equal")
    axes[2].plot(r.t, r.u, label=joints)
    axes[2].set(xlabel="t (s)", ylabel="u (N m)", title="control")
    axes[3].plot(r.t, r.s, label=joints)
    # The IFOTSMC surfaces act on the acceleration error, SMC's and TSMC's on the rate error.
    s_unit = "rad/s²" if r.surface else "rad/s"
    axes[3].set(xlabel="t (s)", ylabel=f"s ({s_unit})", title="sliding variable")
    for a in axes:
        a.legend(fontsize="small")
    if path is not None:
        path = Path(path)
        writable_folder(path)
        # Its Software text names simulate, whose result.png it is (storage.outputs).
        fig.savefig(path, dpi=110, metadata=png_software("simulate"))
    return fig


def paths(runs: Runs, labels: list[str], scenarios: list[str], path: Path) -> Figure:
    """Fig. 4: desired and actual end-effector paths."""
    fig = Figure(figsize=(5.5 * len(scenarios), 5), layout="constrained")
    axes = fig.subplots(1, len(scenarios), squeeze=False)[0]
    for ax, sc in zip(axes, scenarios, strict=True):
        ref = runs[(sc, labels[0])]
        ax.plot(ref.P_d[:, 0], ref.P_d[:, 1], "k--", lw=2, label="desired")
        for lb in labels:
            r = runs[(sc, lb)]
            ax.plot(r.P[:, 0], r.P[:, 1], lw=1, label=_label(lb, r))
        ax.set(title=f"end-effector path, {sc}", xlabel="x (m)", ylabel="y (m)", aspect="equal")
        ax.set_xlim(0.0, 0.132)
        ax.set_ylim(0.11, 0.23)
        ax.legend(fontsize=7)
    return _save(fig, path)


def ee_errors(runs: Runs, labels: list[str], scenario: str, path: Path) -> Figure:
    """Figs. 5-6: x and y end-effector errors against time, linear and log scale."""
    fig = Figure(figsize=(12, 7), layout="constrained")
    ax = fig.subplots(2, 2, sharex=True)
    for lb in labels:
        r = runs[(scenario, lb)]
        for j, axis in enumerate("xy"):
            ax[0, j].plot(r.t, r.ee_error[:, j], lw=0.8, label=_label(lb, r))
            ax[1, j].semilogy(r.t, np.abs(r.ee_error[:, j]) + 1e-14, lw=0.8)
            ax[0, j].set(title=f"{axis} error, {scenario}", ylabel=f"{axis} − {axis}d (m)")
            ax[1, j].set(
                title=f"|{axis} error| (log), {scenario}", ylabel=f"|{axis} − {axis}d| (m)"
            )
    for j in range(2):
        ax[1, j].axhspan(1e-7, 1e-6, color="g", alpha=0.15, label="paper's claim 1e-7 … 1e-6 m")
        ax[0, j].set_ylim(-0.1, 0.1)
    for a in ax.flat:
        a.set_xlabel("t (s)")
        a.tick_params(labelbottom=True)
    ax[0, 0].legend(fontsize=7)
    ax[1, 0].legend(fontsize=7, loc="lower left")
    return _save(fig, path)


def controls(runs: Runs, labels: list[str], scenario: str, path: Path) -> Figure:
    """Fig. 7: the control inputs of each controller."""
    fig = Figure(figsize=(11, 2.4 * len(labels)), layout="constrained")
    axes = fig.subplots(len(labels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, lb in zip(axes, labels, strict=True):
        r = runs[(scenario, lb)]
        ax.plot(r.t, r.u[:, 0], lw=0.5, label="joint 1")
        ax.plot(r.t, r.u[:, 1], lw=0.5, label="joint 2")
        ax.set(title=f"{_label(lb, r)} — {scenario}", ylabel="u (N m)", xlabel="t (s)")
        ax.tick_params(labelbottom=True)
        lim = np.nanpercentile(np.abs(r.u), 99.5) * 1.3 + 1e-9
        ax.set_ylim(-lim, lim)
        ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def adaptive_gains(runs: Runs, labels: list[str], scenarios: list[str], path: Path) -> Figure:
    """Fig. 8: the adaptive switching gains Π̂ of the IFOTSMC runs.

    Π̂ is the rate of the switching term u_sw (rad/s², acceleration level), so rad/s³.
    """
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    ax = fig.subplots(1, 2)
    for sc in scenarios:
        for lb in labels:
            r = runs[(sc, lb)]
            for j in range(2):
                ax[j].plot(r.t, r.Pi_hat[:, j], lw=1, label=f"{_label(lb, r)}, {sc}")
    for j in range(2):
        ax[j].set(title=f"adaptive switching gain Π̂, joint {j + 1}", xlabel="t (s)",
                  ylabel=f"Π̂{'₁₂'[j]} (rad/s³)")  # fmt: skip
    ax[0].legend(fontsize=7)
    return _save(fig, path)


def spectra(
    runs: Runs, labels: list[str], scenario: str, path: Path, cutoff_hz: float = 50.0
) -> Figure:
    """One-sided PSD (Welch) of each control."""
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    ax = fig.subplots(1, 2)
    for lb in labels:
        r = runs[(scenario, lb)]
        if len(r.t) < 16:
            continue
        f, psd = power_spectrum(r.t, r.u)
        for j in range(2):
            ax[j].semilogy(f, psd[:, j] + 1e-20, lw=0.8, label=_label(lb, r))
    for j in range(2):
        ax[j].axvline(cutoff_hz, color="k", ls=":", lw=1,
                      label=f"{cutoff_hz:g} Hz: the table's power ≥ {cutoff_hz:g} Hz (fraction of "
                      "total) is the part from 2 bins left of it on, a tone here whole")  # fmt: skip
        ax[j].set(title=f"PSD of u{j + 1}, {scenario} (whole run)", xlabel="f (Hz)",
                  ylabel=f"PSD of u{j + 1} ((N m)²/Hz)")  # fmt: skip
    ax[0].legend(fontsize=7)
    return _save(fig, path)


def _log_limits(series: list[np.ndarray]) -> tuple[float, float] | None:
    """Log-axis limits from the finite positive samples: a robust span (0.5 - 99.5 %),
    widened to the extremes by at most three decades, so one diverged or vanishing
    sample does not flatten the rest."""
    pos = [v[np.isfinite(v) & (v > 0)] for v in series]
    pos = [v for v in pos if v.size]
    if not pos:
        return None
    lo_r = min(np.percentile(v, 0.5) for v in pos)
    hi_r = max(np.percentile(v, 99.5) for v in pos)
    lo = max(min(v.min() for v in pos), lo_r * 1e-3)
    hi = min(max(v.max() for v in pos), hi_r * 1e3)
    return lo / 2, hi * 2


def lyapunov(runs: Runs, labels: list[str], scenarios: list[str], path: Path) -> Figure:
    """V(t) = sᵀs/2 on a log scale, the y limits from the data; legends below the axes."""
    fig = Figure(figsize=(6.5 * len(scenarios), 5.2), layout="constrained")
    axes = fig.subplots(1, len(scenarios), squeeze=False)[0]
    for ax, sc in zip(axes, scenarios, strict=True):
        vs = []
        for lb in labels:
            r = runs[(sc, lb)]
            unit = S_UNITS.get(r.controller)
            text = _label(lb, r) + (f", V in ({unit})²" if unit else "")
            ax.semilogy(r.t, r.V + 1e-30, lw=0.6, alpha=0.85, label=text)
            vs.append(r.V + 1e-30)
        ax.set(title=f"V = sᵀs/2, {sc}", xlabel="t (s)",
               ylabel="V = sᵀs/2 (unit of s squared, per controller)")  # fmt: skip
        lim = _log_limits(vs)
        if lim is not None:
            ax.set_ylim(*lim)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    return _save(fig, path)


def chattering_window(r, window: tuple[float, float] | None) -> tuple[float, float] | None:
    """The window the report measures a run's chattering over: ``window``, or ``None`` (the
    whole run) for a run that ends before ``window[0] + 0.1`` s (a short or diverged run)."""
    return window if window is not None and r.t[-1] > window[0] + 0.1 else None


def chattering_bars(
    runs: Runs,
    labels: list[str],
    scenarios: list[str],
    path: Path,
    window: tuple[float, float] | None = None,
) -> Figure:
    """Total variation per second of u (mean of the joints), per controller and scenario.

    Over ``window`` (s), as the report's chattering table: for a run that ends
    before ``window[0] + 0.1`` s, over the whole run (the title says so).
    """
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(scenarios)
    x = np.arange(len(labels))
    whole = False
    for k, sc in enumerate(scenarios):
        vals = []
        for lb in labels:
            r = runs[(sc, lb)]
            used = chattering_window(r, window)
            whole |= used is None
            vals.append(np.mean(chattering(r, window=used).tv_per_s))
        ax.bar(x + k * width, vals, width, label=sc)
    ax.set_yscale("log")
    ax.set_xticks(x + width * (len(scenarios) - 1) / 2, labels, fontsize=8)
    where = "whole run" if window is None else f"t in {_window_text(window)}"
    if window is not None and whole:
        where += " (whole run where a run ends before)"
    ax.set(ylabel="TV(u) per second, mean of the joints (N m/s)", xlabel="controller",
           title=f"chattering: total variation of the control over {where}")  # fmt: skip
    ax.legend(title="scenario")
    return _save(fig, path)


def reversal_zoom(sign_run, smooth_run, t0: float, path: Path, half_width: float = 0.05) -> Figure:
    """s, dθ and u_sw near a velocity reversal of joint 1, sign vs tanh friction
    (IFOTSMC runs: s and u_sw at acceleration level, rad/s²)."""
    fig = Figure(figsize=(12, 7.5), layout="constrained")
    ax = fig.subplots(3, 2, sharex=True)
    for col, (r, name) in enumerate(
        ((sign_run, "sign friction (paper)"), (smooth_run, "tanh friction"))
    ):
        unit = S_UNITS.get(r.controller, "unit of s")
        m = (r.t >= t0 - half_width) & (r.t <= t0 + half_width)
        ax[0, col].plot(r.t[m], r.s[m, 0], ".-", ms=2, lw=0.6)
        ax[0, col].set(title=f"{name}: s₁", ylabel=f"s₁ ({unit})")
        ax[1, col].plot(r.t[m], r.dtheta[m, 0], ".-", ms=2, lw=0.6)
        ax[1, col].axhline(0, color="k", lw=0.5)
        ax[1, col].set(title=f"{name}: θ̇₁", ylabel="θ̇₁ (rad/s)")
        ax[2, col].plot(r.t[m], r.u_sw[m, 0], ".-", ms=2, lw=0.6)
        ax[2, col].set(title=f"{name}: switching term u_sw,1", ylabel=f"u_sw,1 ({unit})")
    for a in ax.flat:
        a.set_xlabel("t (s)")
        a.tick_params(labelbottom=True)
    return _save(fig, path)


def robustness_map(grid: dict, labels: list[str], disturbances, coulombs, path: Path) -> Figure:
    """Heat maps of the steady and after-disturbance max joint errors (rad) over
    disturbance size x Coulomb friction, one column per controller; ×: diverged.

    One colour scale for all panels, spanning the finite values plotted; logarithmic
    when they span more than a decade. Each cell's windows are its scenario's own: steady
    from 1 s to the disturbance's onset, or to the end in a cell without a disturbance, which
    has no after-disturbance value. Blank: no value (diverged before the window, or none).
    """
    fig = Figure(figsize=(3.2 * len(labels) + 1.2, 6.4), layout="constrained")
    axes = fig.subplots(2, len(labels), squeeze=False)
    keys = ("steady_max_joint_error_rad", "disturbed_max_joint_error_rad")
    zs = {
        (lb, key): np.array(
            [[grid[(lb, d, c)][key] for d in disturbances] for c in coulombs], float
        )
        for lb in labels
        for key in keys
    }
    shown = {k: np.where(np.isfinite(z) & (z > 0), z, np.nan) for k, z in zs.items()}
    finite = np.concatenate([z[np.isfinite(z)] for z in shown.values()])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (1e-8, 10.0)
    log = vmax > 10 * vmin
    norm = LogNorm(vmin, vmax) if log else Normalize(vmin, vmax)
    # Each cell centred on its grid point, so the ticks and the × marks sit on the cells.
    dd = (disturbances[-1] - disturbances[0]) / max(len(disturbances) - 1, 1) / 2 or 0.5
    dc = (coulombs[-1] - coulombs[0]) / max(len(coulombs) - 1, 1) / 2 or 0.5
    extent = (disturbances[0] - dd, disturbances[-1] + dd, coulombs[0] - dc, coulombs[-1] + dc)
    im = None
    for col, lb in enumerate(labels):
        for row, key in enumerate(keys):
            ax = axes[row, col]
            div = np.array(
                [
                    [grid[(lb, d, c)]["diverged_at_s"] is not None for d in disturbances]
                    for c in coulombs
                ]
            )
            im = ax.imshow(shown[(lb, key)], origin="lower", aspect="auto", norm=norm, cmap="viridis",
                           extent=extent)  # fmt: skip
            ax.set_xticks(disturbances)
            ax.set_yticks(coulombs)
            for (i, j), bad in np.ndenumerate(div):
                if bad:
                    ax.text(
                        disturbances[j],
                        coulombs[i],
                        "×",
                        ha="center",
                        va="center",
                        color="red",
                        fontsize=12,
                    )
            ax.set(title=f"{lb}\n{'steady [1 s, onset)' if row == 0 else 'after the disturbance'}",
                   xlabel="disturbance (N m)", ylabel="Coulomb Fc (N m)")  # fmt: skip
    fig.suptitle(
        "max joint error over disturbance × Coulomb friction (the rest as the paper scenario); "
        "×: diverged; blank: diverged before the window, or none (d = 0: steady to the end)"
    )
    fig.colorbar(im, ax=axes, shrink=0.8,
                 label="max joint error max|e| in the window (rad)" + (", log scale" if log else ""))  # fmt: skip
    return _save(fig, path)


def real_robot(
    table: dict, labels: list[str], factors: dict[str, list[str]], scenario: str, path: Path
) -> Figure:
    """ "Toward the real robot": max error and TV(u)/s against each factor's levels.

    ``table[(scenario, label, factor, level)]`` has ``max_error_rad`` and ``tv_per_s``
    (None where the run diverged: no point is drawn).
    """
    fig = Figure(figsize=(4 * len(factors) + 1.5, 6.5), layout="constrained")
    axes = fig.subplots(2, len(factors), squeeze=False)
    for j, (factor, levels) in enumerate(factors.items()):
        x = np.arange(len(levels))
        for label in labels:
            cells = [table[(scenario, label, factor, lv)] for lv in levels]
            for i, key in enumerate(("max_error_rad", "tv_per_s")):
                y = [np.nan if getattr(c, key) is None else getattr(c, key) for c in cells]
                axes[i, j].semilogy(x, y, "o-", ms=4, label=label)
        for i, what in enumerate(("max |e| after 1 s (rad)", "TV(u)/s (N m/s)")):
            axes[i, j].set_xticks(x, levels, fontsize=8)
            axes[i, j].set(xlabel=factor, ylabel=what)
            axes[i, j].grid(alpha=0.3)
        axes[0, j].set_title(factor)
    # Beside the panels, not in one: inside the first it hid the points at 1000 Hz.
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right upper", fontsize=8)
    fig.suptitle(f"toward the real robot, {scenario}: one factor at a time from 1 kHz with ideal "
                 "sensors (no point: the run diverged)")  # fmt: skip
    return _save(fig, path)


def long_horizons(rows: dict, scenarios: tuple[str, ...], path: Path) -> Figure:
    """The adaptive estimates over the long horizon, on a log scale: the switching gain Π̂
    (largest over the joints, rad/s³) and the weights' norm ‖θ̂‖ of every adaptive law, as
    printed (solid) and with each remedy (dashed); a run ends where it left the workspace.

    Parameters
    ----------
    rows : dict
        ``{(law, remedy, scenario): row}`` of
        :func:`~fivebar_smc.toolbox.app.long_horizons.long_row`.
    scenarios : tuple of str
        One column each.
    path : Path
        Where the PNG goes.
    """
    fig = Figure(figsize=(13, 9), layout="constrained")
    ax = fig.subplots(2, len(scenarios), squeeze=False)
    names = (("Pi_hat", "switching gain Π̂ (rad/s³)"), ("theta_hat_norm", "weights ‖θ̂‖"))
    runs = list(dict.fromkeys((law, remedy) for law, remedy, _ in rows))
    colour = {run: f"C{k % 10}" for k, run in enumerate(runs)}  # one colour a run, every panel
    for j, sc in enumerate(scenarios):
        for i, (name, title) in enumerate(names):
            series = []
            for (law, remedy, s), row in rows.items():
                if s != sc or name not in row["series"]:
                    continue
                x = np.asarray(row["series"][name], float)
                series.append(x)
                printed = remedy == "as printed"
                label = law if printed else f"{law}, {remedy}"
                if row["left_at_s"] is not None:
                    label += f" (left at {row['left_at_s']:.0f} s)"
                ax[i, j].plot(row["series"]["t"], x, lw=1.2 if printed else 1, label=label,
                              ls="-" if printed else "--", color=colour[(law, remedy)])  # fmt: skip
            limits = _log_limits(series)
            ax[i, j].set(title=f"{title}, {sc}", xlabel="t (s)", ylabel=title, yscale="log")
            if limits is not None:
                ax[i, j].set_ylim(*limits)
            ax[i, j].legend(fontsize=6)
    return _save(fig, path)
