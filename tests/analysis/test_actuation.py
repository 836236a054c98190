"""Actuator usage (DESIGN §12): peak torque and the share of samples at the limit."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.analysis import SignalError, actuator_usage


def test_a_known_command_gives_its_figures():
    t = np.linspace(0, 1, 1001)
    cmd = np.column_stack([3 * np.sin(2 * np.pi * t), np.full_like(t, 0.5)])
    limits = [1.5, 1.0]
    usage = actuator_usage(u=np.clip(cmd, -1.5, 1.5), u_cmd=cmd, torque_limit_Nm=limits)
    # |3 sin| > 1.5 on 2/3 of a period (where |sin| > 1/2)
    assert usage.saturated_fraction[0] == pytest.approx(2 / 3, abs=2e-3)
    assert usage.saturated_fraction[1] == 0.0
    assert usage.peak_abs_u_Nm == [1.5, 0.5]
    assert usage.peak_abs_u_cmd_Nm[0] == pytest.approx(3.0, rel=1e-5)


def test_without_a_limit_nothing_saturates_and_the_limit_reads_none():
    u = np.array([[10.0, -20.0], [1.0, 2.0]])
    usage = actuator_usage(u=u, torque_limit_Nm=[np.inf, np.inf])
    assert usage.torque_limit_Nm is None and usage.saturated_fraction == [0.0, 0.0]
    assert usage.peak_abs_u_cmd_Nm == usage.peak_abs_u_Nm == [10.0, 20.0]


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"u": np.zeros((0, 2))}, r"u has shape \(0, 2\)|no samples"),
        ({"u": np.ones((3, 2)), "u_cmd": np.ones((3, 1))}, r"u_cmd has shape \(3, 1\); u has \(3, 2\)"),
        ({"u": np.ones((3, 2)), "torque_limit_Nm": [1.0]}, r"torque_limit_Nm=\[1.0\]: needs 2 numbers > 0"),
        ({"u": np.ones((3, 2)), "torque_limit_Nm": [1.0, 0.0]}, r"needs 2 numbers > 0"),
        ({"u": np.array([[1.0, np.nan]])}, r"u\[0, 1\] = nan: not finite"),
    ],
)  # fmt: skip
def test_bad_signals_are_refused_with_the_value(kwargs, pattern):
    with pytest.raises(SignalError, match=pattern):
        actuator_usage(**kwargs)


@pytest.mark.parametrize(
    ("actuator", "with_cmd", "share", "reason"),
    [
        ({"torque_limit_Nm": [1.0], "lag_s": 0.0}, True, [0.5, 0.25], None),
        ({"torque_limit_Nm": [1.0, 2.0], "lag_s": 0.0}, True, [0.5, 0.0], None),
        ({"torque_limit_Nm": None, "lag_s": 0.0}, False, [0.0, 0.0], None),
        ({"torque_limit_Nm": [1.0], "lag_s": 0.0}, False, None, "not u_cmd"),
        (None, True, None, "records no torque limit"),
        ({"lag_s": 0.002}, True, None, "records no torque limit"),
    ],
)  # fmt: skip
def test_a_saved_runs_share_at_the_limit_is_measured_only_where_the_file_can_tell(
    actuator, with_cmd, share, reason
):
    from types import SimpleNamespace

    from fivebar_smc.analysis.summary import recorded_usage

    cmd = np.array([[2.0, 0.5], [0.5, 1.5], [-3.0, 0.0], [0.0, -0.2]])
    limit = np.array([1.0, 1.0])
    saved = SimpleNamespace(t=np.arange(4.0), u=np.clip(cmd, -limit, limit),
                            u_cmd=cmd if with_cmd else None, actuator=actuator)  # fmt: skip
    got = recorded_usage(saved)
    assert got["peak_abs_u_Nm"] == [1.0, 1.0]
    assert got["peak_abs_u_cmd_Nm"] == ([3.0, 1.5] if with_cmd else None)
    assert got["saturated_fraction"] == share
    if reason is None:
        assert "saturation_not_measured" not in got
    else:
        assert reason in got["saturation_not_measured"]
    assert recorded_usage(saved, (2.0, None))["peak_abs_u_Nm"] == [1.0, 0.2]  # the window's


@pytest.mark.parametrize("limit", ["five", [1.0, 2.0, 3.0], {"a": 1}])
def test_a_damaged_record_of_the_limit_is_refused_with_its_value(limit):
    from types import SimpleNamespace

    from fivebar_smc.analysis.summary import recorded_usage

    saved = SimpleNamespace(t=np.arange(3.0), u=np.ones((3, 2)), u_cmd=np.ones((3, 2)),
                            actuator={"torque_limit_Nm": limit})  # fmt: skip
    with pytest.raises(SignalError, match="torque_limit_Nm"):
        recorded_usage(saved)
