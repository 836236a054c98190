"""One run's figure, drawn by the app (results return data; nothing below the app plots)."""

from __future__ import annotations

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fivebar_smc.toolbox.app.figures import plot_result
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.experiment import run_experiment

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(functions):
    return run_experiment("smc", "nominal", duration=0.2, functions=functions)


def test_plot_result_draws_the_run_and_writes_a_png(run, tmp_path):
    fig = plot_result(run, tmp_path / "new" / "r.png")  # the folder is created
    assert (tmp_path / "new" / "r.png").read_bytes()[:8] == PNG
    assert isinstance(fig, Figure) and fig.get_suptitle() == "smc — nominal"
    assert [a.get_ylabel() for a in fig.axes] == ["|e| (rad)", "y (m)", "u (N m)", "s (rad/s)"]
    # Each joint's line holds the run's samples.
    errors, _, control, _ = fig.axes
    assert len(errors.lines) == run.n and len(control.lines) == run.n
    assert list(control.lines[0].get_ydata()) == list(run.u[:, 0])
    FigureCanvasAgg(fig).draw()  # renders with Agg, no pyplot and no global backend


def test_plot_result_draws_into_the_axes_given(run):
    fig = Figure()
    axes = fig.subplots(2, 2).ravel()
    assert plot_result(run, ax=axes) is fig
    assert axes[3].get_ylabel() == "s (rad/s)"
    with pytest.raises(InputError, match="ax: 3 axes given; allowed 4"):
        plot_result(run, ax=axes[:3])


def test_plot_result_is_public():
    from fivebar_smc.toolbox import plot_result as public

    assert public is plot_result
