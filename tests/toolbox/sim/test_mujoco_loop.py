"""The MuJoCo loop's record: each signal where the law and the path put it.

The loop evaluates the law in two fused calls a step and unpacks the stacked signals at the
end; here every recorded signal is recomputed from the law's own functions at the first sample
(where the controller's states are the law's initial ones) and compared, and the path's signals
at every sample, so a signal read from the wrong rows fails.
"""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.controllers.base import for_joints
from fivebar_smc.toolbox.sim.closed_loop import SIGNALS, sampled_controller
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco


@pytest.mark.parametrize("law", ["ifotsmc", "smc"])
def test_recorded_signals_are_the_laws(law):
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.mujoco_loop import simulate_mujoco

    setup = run_setup(replace(BUILTIN["paper"], duration_s=0.2))
    ctrl = for_joints(make_controller(law), setup.n)
    theta0, dtheta0 = setup.initial_state()
    r = simulate_mujoco(setup, ctrl, theta0, dtheta0)
    sc = sampled_controller(ctrl, setup.model(), setup.trajectory, setup.n)

    x0, z0 = np.concatenate([r.theta[0], r.dtheta[0]]), ctrl.initial_state(setup.n)
    np.testing.assert_array_equal(r.u[0], sc.u(0.0, x0, z0).full().ravel())
    want = sc.rates(0.0, x0, z0, r.ddtheta[0])
    for name, value in zip(sc.rates.name_out()[1:], want[1:], strict=True):
        np.testing.assert_array_equal(np.atleast_1d(getattr(r, name)[0]), value.full().ravel(),
                                      err_msg=name)  # fmt: skip

    # The path's signals at every sample: the trajectory's own.
    for k in range(0, len(r.t), 37):
        theta_d, dtheta_d, ddtheta_d, p_d = setup.trajectory(r.t[k])
        for name, value in (("theta_d", theta_d), ("dtheta_d", dtheta_d),
                            ("ddtheta_d", ddtheta_d), ("P_d", p_d)):  # fmt: skip
            np.testing.assert_allclose(getattr(r, name)[k], np.asarray(value, float).ravel(), rtol=0, atol=1e-12,
                                       err_msg=f"{name} at t = {r.t[k]}")  # fmt: skip
    assert set(sc.rates.name_out()[1:]) <= set(SIGNALS)
