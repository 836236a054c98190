"""Each control law and adaptive law against its equation, on random states (no simulation).

The references below are written straight from the paper / DESIGN §5 in NumPy,
independently of the CasADi implementation.
"""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from laws import evaluate, random_values

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import InputError, TheoryWarning
from fivebar_smc.toolbox.sim.plant import ControlModel
from fivebar_smc.toolbox.sim.scenario import BUILTIN


def sig(x, mu):
    return np.sign(x) * np.abs(x) ** mu


def rbf(z, nodes=7, span=1.5, d=3.0):
    c = np.linspace(-span, span, nodes)
    return np.array([np.exp(-np.sum((z - cj) ** 2) / (2 * d**2)) for cj in c])


def M_hat(functions, theta):
    return np.array(functions["M_a"](theta, BUILTIN["paper"].estimated_plant().vector()))


def F_model(functions, theta, dtheta):
    M, C = (
        np.array(x)
        for x in functions["mass_coriolis"](
            theta, dtheta, BUILTIN["paper"].estimated_plant().vector()
        )
    )
    return -np.linalg.solve(M, C @ dtheta)


@pytest.mark.parametrize("surface", ["full-order", "printed"])
def test_ifotsmc_law_and_adaptive_laws(functions, model, rng, surface):
    w1, w2, m1, m2, varpi, gamma, kappa = 20.0, 7.0, 0.5, 0.6, 0.1, 0.05, 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        ctrl = make_controller("ifotsmc", surface=surface)
    for _ in range(20):
        nz = sum(ctrl.state_sizes(2).values())
        v = random_values(rng, functions, nz)
        u, zdot, sigs = evaluate(ctrl, model, v)
        z = v["z"]
        F_hat, theta_hat, u_sw, Pi_hat = z[0:2], z[2:16].reshape(2, 7).T, z[16:18], z[18:20]
        e, de = v["theta"] - v["theta_d"], v["dtheta"] - v["dtheta_d"]
        dde = v["ddtheta"] - v["ddtheta_d"]
        if surface == "printed":
            integral = z[20:22]
            term = integral  # (4), (23)
        else:
            term = w2 * sig(de, m2) + w1 * sig(e, m1)
        s = dde + term
        u_ref = -M_hat(functions, v["theta"]) @ (F_hat - v["ddtheta_d"] + term + u_sw)  # (22)
        psi = rbf(np.concatenate([e, de, v["theta_d"], v["dtheta_d"], v["ddtheta_d"]]))
        rates = [
            theta_hat.T @ psi,
            (np.outer(psi, s) / kappa).T.ravel(),
            (Pi_hat + varpi) * np.sign(s),
            np.abs(s) / gamma,
        ]
        if surface == "printed":
            rates.append(w1 * sig(e, m1) + w2 * sig(de, m2))
        np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(sigs["s"], s, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(zdot, np.concatenate(rates), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("surface", ["full-order", "printed"])
def test_ifotsmc_model_law(functions, model, rng, surface):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        ctrl = make_controller("ifotsmc-model", surface=surface)
    for _ in range(20):
        v = random_values(rng, functions, sum(ctrl.state_sizes(2).values()))
        u, zdot, sigs = evaluate(ctrl, model, v)
        e, de = v["theta"] - v["theta_d"], v["dtheta"] - v["dtheta_d"]
        u_sw = v["z"][:2]
        term = v["z"][2:4] if surface == "printed" else 7 * sig(de, 0.6) + 20 * sig(e, 0.5)
        F = F_model(functions, v["theta"], v["dtheta"])
        np.testing.assert_allclose(
            u, -M_hat(functions, v["theta"]) @ (F - v["ddtheta_d"] + term + u_sw), rtol=1e-12
        )  # (8)-(9)
        s = v["ddtheta"] - v["ddtheta_d"] + term
        np.testing.assert_allclose(zdot[:2], (5 + 0.1) * np.sign(s), rtol=1e-15)  # (10)
        np.testing.assert_allclose(sigs["F_hat"], F, rtol=1e-12)


def test_smc_law(functions, model, rng):
    ctrl = make_controller("smc")
    for _ in range(20):
        v = random_values(rng, functions, 14)
        u, zdot, sigs = evaluate(ctrl, model, v)
        e, de = v["theta"] - v["theta_d"], v["dtheta"] - v["dtheta_d"]
        s = de + 10 * e  # (40)
        psi = rbf(np.concatenate([e, de, v["theta_d"], v["dtheta_d"], v["ddtheta_d"]]))
        W = v["z"].reshape(2, 7).T
        inner = W.T @ psi - v["ddtheta_d"] + 10 * de + 20 * s + 5 * np.sign(s)  # (46)
        np.testing.assert_allclose(u, -M_hat(functions, v["theta"]) @ inner, rtol=1e-12)
        np.testing.assert_allclose(zdot, (np.outer(psi, s) / 0.5).T.ravel(), rtol=1e-12)
        np.testing.assert_allclose(sigs["s"], s, rtol=1e-14)


def test_tsmc_law(functions, model, rng):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        ctrl = make_controller("tsmc")
    for _ in range(20):
        v = random_values(rng, functions, 14)
        u, zdot, sigs = evaluate(ctrl, model, v)
        e, de = v["theta"] - v["theta_d"], v["dtheta"] - v["dtheta_d"]
        s = e + 2 * sig(de, 0.8)  # (47)
        psi = rbf(np.concatenate([e, de, v["theta_d"], v["dtheta_d"], v["ddtheta_d"]]))
        W = v["z"].reshape(2, 7).T
        inner = (
            W.T @ psi - v["ddtheta_d"] + 0.5 / 0.8 * sig(de, 1.2) + 20 * s + 5.1 * np.sign(s)
        )  # (54)
        np.testing.assert_allclose(u, -M_hat(functions, v["theta"]) @ inner, rtol=1e-12)
        np.testing.assert_allclose(zdot, (np.outer(psi, s) / 0.5).T.ravel(), rtol=1e-12)
        np.testing.assert_allclose(sigs["s"], s, rtol=1e-14)


def test_general_F_Q_model_form():
    # ControlModel.from_F_Q: the paper's general class x'' = F + Q u; Q^-1 v by a solve.
    Q = ca.DM([[2.0, 0.3], [0.3, 1.0]])
    m = ControlModel.from_F_Q(lambda th, dth: -dth, lambda th, dth: Q)
    v = ca.DM([1.0, -2.0])
    np.testing.assert_allclose(np.array(m.Q_inv_times(ca.DM.zeros(2), ca.DM.zeros(2), v)).ravel(),
                               np.linalg.solve(np.array(Q), [1.0, -2.0]), rtol=1e-15)  # fmt: skip


@pytest.mark.parametrize(
    ("name", "kwargs", "match"),
    [
        ("ifotsmc", {"mu1": 0.0}, "mu1=0.0: must be a finite number > 0"),
        ("ifotsmc", {"mu2": -0.5}, "mu2=-0.5"),
        ("ifotsmc", {"omega1": -20.0}, "omega1=-20.0"),
        ("ifotsmc", {"gamma": 0.0}, "gamma=0.0"),
        ("ifotsmc", {"kappa": float("nan")}, "kappa=nan"),
        ("ifotsmc", {"surface": "integral"}, "surface='integral': allowed 'printed', 'full-order'"),
        ("ifotsmc-model", {"Xi": -5.0}, "Xi=-5.0"),
        ("smc", {"K": 0.0}, "K=0.0"),
        ("smc", {"K_V": (20.0, -1.0)}, r"K_V=\(20.0, -1.0\)"),
        ("tsmc", {"beta_inv": (0.0, 2.0)}, "beta_inv"),
        ("smc", {"alpha_": 3.0}, r"unknown parameter\(s\) \['alpha_'\]"),
        ("pid", {}, "controller 'pid': allowed ifotsmc, smc, tsmc, ifotsmc-model"),
    ],
)
def test_uncomputable_parameters_are_errors(name, kwargs, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        with pytest.raises(InputError, match=match):
            make_controller(name, **kwargs)


def test_surface_is_only_for_ifotsmc():
    with pytest.raises(InputError, match="applies only to ifotsmc"):
        make_controller("smc", surface="printed")


def test_rbf_width_must_be_positive():
    from fivebar_smc.toolbox.controllers import RBFNetwork

    with pytest.raises(InputError, match=r"width=0\.0"):
        RBFNetwork(width=0.0)


def test_wrong_gain_vector_length_is_an_error():
    with pytest.raises(InputError, match=r"K_V=.*needs 2 numbers"):
        make_controller("smc", K_V=(20.0,)).state_sizes(2)


def test_theory_warnings_name_the_assumption():
    with pytest.warns(TheoryWarning, match=r"mu2=0.6 differs from 2 mu1 / \(1 \+ mu1\) = 0.666667"):
        make_controller("ifotsmc")
    with pytest.warns(TheoryWarning, match=r"alpha=0.8 is outside \(1, 2\)"):
        make_controller("tsmc")
    with pytest.warns(TheoryWarning, match=r"mu1=1.5 is outside \(0, 1\)"):
        make_controller("ifotsmc", mu1=1.5, mu2=1.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", TheoryWarning)
        make_controller("ifotsmc", mu2=2 / 3)  # consistent: no warning
        make_controller("tsmc", alpha=1.5)


@pytest.mark.parametrize(
    ("shape", "shared"),
    [({}, True), ({"nodes": 6}, True), ({"nodes": 2}, True),
     ({"inputs": 15, "nodes": 9, "centre_span": 1.5, "width": 1.0}, True),
     ({"inputs": 15, "nodes": 9, "centre_span": 2.0, "width": 1.0}, False),
     ({"nodes": 1}, False), ({"centre_span": 50.0, "width": 1.0}, False)],
    ids=["paper", "even", "two", "wide-input", "wider-input", "one-node", "wide-centres"],
)  # fmt: skip
def test_activations_are_each_nodes_gaussian_to_rounding_from_tiny_to_huge_inputs(shape, shared):
    # Two exp a call and products between neighbours (or one exp a node where the centres
    # are too wide for that): against exp(-|z - c_j|^2 / (2 d^2)) term by term, within a few
    # roundings of the exponent; a node below 1e-30 may be 0, never NaN or large.
    from fivebar_smc.toolbox.controllers import RBFNetwork

    net = RBFNetwork(**shape)
    z = ca.SX.sym("z", net.inputs)
    psi = ca.Function("psi", [z], [net.activations(z)])
    centres, rng = net.centres(), np.random.default_rng(1)
    for spread in (0.1, 1.0, 3.0, 10.0, 100.0, 1e5, 1e200):
        for _ in range(100):
            x = rng.standard_normal(net.inputs) * spread
            with np.errstate(over="ignore"):
                exponent = -np.sum((x[None] - centres) ** 2, axis=1) / (2 * net.width**2)
            exact, got = np.exp(exponent), np.array(psi(x)).ravel()
            assert np.all(np.isfinite(got))
            big = exact > 1e-30
            bound = 8 * np.finfo(float).eps * (1 + np.abs(exponent[big])) * exact[big]
            assert np.all(np.abs(got[big] - exact[big]) <= bound)
            assert np.all(np.abs(got[~big]) <= 1e-29)
    assert net.shares_exponentials() == shared


@pytest.mark.parametrize("given", [[20.0, 30.0], np.array([20.0, 30.0])], ids=["list", "array"])
def test_per_joint_gains_given_as_a_list_or_an_array_make_the_same_law(given):
    # Kept as the tuple the field declares: the law is a value (a list once made it
    # unhashable, and its first run raised "unhashable type").
    from fivebar_smc.toolbox.controllers import law_key

    law = make_controller("smc", K_V=given)
    assert law == make_controller("smc", K_V=(20.0, 30.0))
    assert law.params.K_V == (20.0, 30.0) and all(type(v) is float for v in law.params.K_V)
    assert law_key(law) is law
