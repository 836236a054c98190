"""Every result carries how it was made, and `simulate --from` makes it again, bit for bit."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from cli_runs import run
from user_laws import PD_MODULE

from fivebar_smc.toolbox import SimulationResult

SCENARIO = """base = "paper"
duration_s = 1.2
dt_s = 0.0005
[plant]
m11 = 0.85
[friction]
coulomb_Nm = 0.25
[disturbance]
torque_Nm = [1.0, 0.5]
onset_s = 0.6
"""
ARRAYS = ("t", "theta", "dtheta", "u", "s", "F_hat", "Pi_hat", "theta_hat_norm")


@pytest.fixture
def original(tmp_path, capsys):
    toml = tmp_path / "mine.toml"
    toml.write_text(SCENARIO)
    out = tmp_path / "first"
    code, _, err = run(capsys, "simulate", "--controller", "ifotsmc", "--scenario", str(toml),
                        "--set", "mu2=0.6666666666666666", "--set", "K_V=20,20", "--set", "rbf.width=2.5",
                        "--set", "u_sw0=0.1,-0.1", "--out", str(out))  # fmt: skip
    if code and "unknown parameter" in err:  # K_V is not an IFOTSMC gain: drop it
        code, _, err = run(capsys, "simulate", "--controller", "ifotsmc", "--scenario", str(toml),
                            "--set", "mu2=0.6666666666666666", "--set", "rbf.width=2.5",
                            "--set", "u_sw0=0.1,-0.1", "--out", str(out))  # fmt: skip
    assert code == 0, err
    return out


def test_every_output_records_the_whole_run(original):
    summary = json.loads((original / "summary.json").read_text())
    prov = summary["provenance"]
    assert prov["fivebar_smc"] and "casadi" in prov and "git_commit" in prov
    assert prov["controller"]["name"] == "ifotsmc"
    params = prov["controller"]["params"]
    assert params["mu2"] == 0.6666666666666666 and params["rbf"]["width"] == 2.5
    assert params["u_sw0"] == [0.1, -0.1]
    sc = prov["scenario"]
    assert (sc["name"], sc["duration_s"], sc["dt_s"]) == ("mine", 1.2, 0.0005)
    assert sc["parameters"] == [["m11", 0.85]] and sc["friction"]["coulomb_Nm"] == 0.25
    assert sc["disturbance"] == {"torque_Nm": [1.0, 0.5], "onset_s": 0.6, "enters": "torque"}
    assert prov["integration"] == {"method": "rk4", "dt": 0.0005, "rtol": 1e-08, "atol": 1e-10,
                                   "backend": "compiled", "save_every": 1}  # fmt: skip
    assert prov["plant"] == "model"
    npz = SimulationResult.from_npz(original / "result.npz")
    assert npz.provenance == prov
    header = json.loads((original / "result.csv").read_text().splitlines()[0][1:])
    assert header["provenance"] == prov


@pytest.mark.parametrize("source", ["folder", "summary.json", "result.npz", "folder of the npz"])
def test_simulate_from_a_result_runs_it_again_bit_for_bit(original, tmp_path, capsys, source):
    path = original if source == "folder" else original / source
    if source == "folder of the npz":  # a folder that kept the result alone
        path = tmp_path / "kept"
        path.mkdir()
        shutil.copy(original / "result.npz", path)
    again = tmp_path / "again"
    code, _, err = run(capsys, "simulate", "--from", str(path), "--out", str(again))
    assert code == 0, err
    a = SimulationResult.from_npz(original / "result.npz")
    b = SimulationResult.from_npz(again / "result.npz")
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.provenance["scenario"] == b.provenance["scenario"]
    assert a.provenance["controller"] == b.provenance["controller"]


def test_from_refuses_what_it_cannot_rerun(original, tmp_path, capsys):
    code, _, err = run(capsys, "simulate", "--from", str(original), "--controller", "smc")
    assert code == 2 and "--from replaces --controller" in err
    stray = tmp_path / "x.json"
    stray.write_text("{}")
    code, _, err = run(capsys, "simulate", "--from", str(stray))
    assert code == 2 and "no provenance" in err and len(err.strip().splitlines()) == 1
    bad = json.loads((original / "summary.json").read_text())
    bad["provenance"]["controller"]["params"]["omega9"] = 1.0
    stray.write_text(json.dumps(bad))
    code, _, err = run(capsys, "simulate", "--from", str(stray))
    assert code == 2 and "omega9" in err
    code, _, err = run(capsys, "simulate")
    assert code == 2 and "--controller" in err


LAW = PD_MODULE.replace("SIGNAL", '"s"')


def test_a_user_laws_code_is_recorded_and_a_rerun_of_changed_code_says_so(
    tmp_path, capsys, monkeypatch
):
    # The trial's case: a law's file changed between a run and its re-run, which then gave
    # other figures with nothing to say why (a changed description is warned about).
    import hashlib

    law = tmp_path / "my_pd49.py"
    law.write_text(LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    code, _, err = run(capsys, "simulate", "--controller", "my_pd49:PD", "--scenario", "nominal",
                       "--duration", "0.3", "--out", str(tmp_path / "run"))  # fmt: skip
    assert code == 0, err
    prov = json.loads((tmp_path / "run" / "summary.json").read_text())["provenance"]
    assert prov["law_source"] == {"file": str(law.resolve()),
                                  "sha256": hashlib.sha256(LAW.encode()).hexdigest()}  # fmt: skip
    again = ["simulate", "--from", str(tmp_path / "run"), "--allow-import", "my_pd49", "--json"]
    code, _, err = run(capsys, *again)
    assert code == 0 and "differs" not in err, err
    law.write_text(LAW.replace("kp: float = 400.0", "kp: float = 300.0"))
    with pytest.warns(UserWarning, match=r"law 'my_pd49:PD': its code here .* differs from the "
                                         r"code the run was made with"):  # fmt: skip
        code, _, err = run(capsys, *again)
    assert code == 0, err
    # A built-in law's code is the package's, which its version and commit name.
    code, out, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--json")
    assert code == 0 and "law_source" not in json.loads(out)["provenance"], err
