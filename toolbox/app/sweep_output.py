"""The files of a Monte-Carlo sweep: ``samples.csv``, ``summary.json``, ``histograms.png``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..storage.atomic import publish_folder
from ..storage.outputs import png_software
from ..studies.sweep import METRIC_UNITS, METRICS, SweepResult


def write_sweep(result: SweepResult, out: Path) -> list[Path]:
    """``samples.csv`` (sampled values and figures), ``summary.json`` and ``histograms.png`` into ``out``."""

    def fill(folder: Path) -> None:
        header = ["sample", *result.names, "diverged_at_s", *METRICS]
        lines = [",".join(header)]
        for k, r in enumerate(result.rows):
            vals = [
                str(k),
                *(f"{v:.17g}" for v in result.values[k]),
                "" if r["diverged_at_s"] is None else f"{r['diverged_at_s']:g}",
            ]
            vals += [f"{r[m]:.17g}" for m in METRICS]
            lines.append(",".join(vals))
        (folder / "samples.csv").write_text("\n".join(lines) + "\n")
        meta = {"controller": result.controller, "samples": result.samples, "seed": result.seed,
                "wall_s": result.wall_s, "summary": result.summary(),
                "not_measured": result.not_measured, "provenance": result.provenance}  # fmt: skip
        (folder / "summary.json").write_text(json.dumps(meta, indent=1))
        fig = Figure(figsize=(13, 6.5), layout="constrained")
        axes = fig.subplots(2, 3)
        for ax, m in zip(axes.ravel(), METRICS, strict=True):
            v = np.array([r[m] for r in result.rows], float)
            shown = v[np.isfinite(v) & (v > 0)]
            if len(shown):
                ax.hist(np.log10(shown), bins=30)
            ax.set(title=panel_title(m, len(shown), len(v)),
                   xlabel=f"log10 of {m} ({METRIC_UNITS[m]})", ylabel="samples")  # fmt: skip
        fig.suptitle(f"{result.controller}: {result.samples} samples, seed {result.seed}")
        fig.savefig(folder / "histograms.png", dpi=90, metadata=png_software("sweep"))

    publish_folder(Path(out), fill)
    return sorted(Path(out).iterdir())


def panel_title(metric: str, shown: int, samples: int) -> str:
    """A histogram's title: the metric, and how many of the samples it shows where not all
    (a log scale shows no zero, and a sample without the metric's window has no value:
    say so rather than let a panel of 2 read as the sweep)."""
    if shown == samples:
        return metric
    return f"{metric}\n{shown} of {samples} shown (the rest 0 or no value)"
