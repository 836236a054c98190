"""Every built-in mechanism built in MuJoCo from its description, against our derivation.

The reference is the linkage's reduced dynamics ``M_a^-1 (tau - C_a th_a' - G_a)``,
lambdified at the description's defaults. Closed chains are assembled here by
Newton on ``phi`` over the passive angles, on the description's branch side; the
passive rates come from MuJoCo's own closure Jacobian (``set_active_state``), so
nothing of our ``W`` enters MuJoCo's side.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pytest
import sympy as sp

from fivebar_smc.derivation.description import MechanismDescription, parse_description
from fivebar_smc.derivation.description_files import builtin_mechanisms, description_text
from fivebar_smc.toolbox.dynamics.checks import REGION_CENTRE, TOLERANCES

pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco

MECHANISMS = builtin_mechanisms()
STATES = 10
#: Serial arms: no constraint to soften, so soft = exact = plain mj_forward.
SERIAL_SOFT = 1e-9
#: The five-bar's actuated angles (rad) whose elbows-out assembly puts P at the paper's
#: REGION_CENTRE (0.066, 0.17) m; sampled +-0.1 rad about them (P within ~3 cm, asserted).
FIVE_BAR_THETA = np.array([2.4638, 0.6778])


@dataclass(frozen=True)
class Reference:
    """A derived mechanism and its numeric functions at the defaults."""

    description: MechanismDescription
    forward: object  # (q, dtheta_a, tau) -> theta_a_ddot
    phi: object  # q -> phi, shape (2 n_c,)
    phi_q: object  # q -> Phi_q, shape (2 n_c, n)
    sides: object  # q -> per closure, cross((K_b - K_a), (C - K_a)): > 0 on the left
    joints: object  # q -> every chain's joint positions, shape (n + n_chains, 2)
    W: object  # q -> W, shape (n, n_a)

    @property
    def linkage(self):
        return self.description.linkage


def _load(text: str, source: str) -> Reference:
    d = parse_description(text, source)
    L = d.linkage.derive()
    q, dth, p = list(L.q), list(L.dtheta_a), list(L.parameters)
    values = list(d.defaults.values())  # in the order of L.parameters

    def fn(expr):
        f = sp.lambdify((q, dth, p), expr, "numpy")

        def at(qv, dv=None):  # dv: the actuated rates, needed by C_a only
            dv = np.zeros(len(dth)) if dv is None else dv
            return np.array(f(qv, dv, values), dtype=float)

        return at

    M_a, C_a, G_a = fn(L.M_a), fn(L.C_a), fn(L.G_a)

    def forward(qv, dv, tau):
        rhs = np.asarray(tau, float) - C_a(qv, dv) @ dv - G_a(qv).ravel()
        return np.linalg.solve(M_a(qv), rhs)

    sides = []
    for a, b in L.closures:
        # The closing joint's side of the line from each point's known joint (the proximal
        # joint of the link ending there) to the other's, as ``branches`` defines it.
        ka, kb = (_proximal(L, x) for x in (a, b))
        c = L.point(a)
        sides.append((kb[0] - ka[0]) * (c[1] - ka[1]) - (kb[1] - ka[1]) * (c[0] - ka[0]))
    joints = sp.Matrix([list(pt.T) for ch in L.chains for pt in L.joint_positions(ch)])
    closed = bool(L.closures)  # a serial arm has no phi to lambdify (an empty matrix)
    return Reference(d, forward, fn(L.phi) if closed else None, fn(L.Phi_q) if closed else None,
                     fn(sp.Matrix(sides)) if closed else None, fn(joints), fn(L.W))  # fmt: skip


def _proximal(L, point: str) -> sp.Matrix:
    for chain in L.chains:
        joints = L.joint_positions(chain)
        if chain.name == point:
            return joints[-2]
        for k, lk in enumerate(chain.links):
            if lk.name == point:
                return joints[k]
    raise ValueError(point)


@functools.cache
def reference(name: str) -> Reference:
    # Derived once per module run (the three-link arm takes ~7 s).
    return _load(*description_text(name))


@pytest.fixture(scope="module", params=MECHANISMS)
def ref(request) -> Reference:
    return reference(request.param)


def _assemble(ref: Reference, theta: np.ndarray) -> np.ndarray:
    """All coordinates closing the loops at actuated ``theta``, on the branch side."""
    L = ref.linkage
    a, p = list(L.active_index), list(L.passive_index)
    want = np.array([1.0 if b == "left" else -1.0 for b in ref.description.branches])
    grid = np.linspace(-np.pi, np.pi, 8, endpoint=False)
    for seed in np.array(np.meshgrid(*[grid] * len(p))).reshape(len(p), -1).T:
        q = np.zeros(len(L.q))
        q[a], q[p] = theta, seed
        for _ in range(40):
            step = np.linalg.lstsq(ref.phi_q(q)[:, p], ref.phi(q).ravel(), rcond=None)[0]
            q[p] -= step
            if np.max(np.abs(step)) < 1e-15:
                break
        jp = ref.phi_q(q)[:, p]
        if (np.max(np.abs(ref.phi(q))) < 1e-14 and np.all(want * ref.sides(q).ravel() > 1e-4)
                and np.linalg.cond(jp) < 1e4):  # fmt: skip
            return q
    raise AssertionError(f"{ref.description.name}: no assembly at theta={theta}")


def _states(ref: Reference, n: int = STATES, seed: int = 0):
    """``n`` random ``(q, dtheta_a, tau)``: rad, rad/s, N m."""
    rng = np.random.default_rng(seed)
    L, na = ref.linkage, ref.description.n
    out = []
    for _ in range(n):
        if not L.closures:
            q = rng.uniform(-np.pi, np.pi, len(L.q))
        elif ref.description.name == "five-bar":
            q = _assemble(ref, FIVE_BAR_THETA + rng.uniform(-0.1, 0.1, 2))
            tip = ref.joints(q)[2]  # the left chain's tip: P
            assert np.hypot(*(tip - REGION_CENTRE)) < 0.03, tip
        else:
            q = _assemble(ref, rng.uniform(0.0, 2 * np.pi, na))
        out.append((q, rng.uniform(-2.0, 2.0, na), rng.uniform(-1.0, 1.0, na)))
    return out


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _mujoco(ref: Reference, q: np.ndarray, dth: np.ndarray):
    from fivebar_smc.toolbox.dynamics.mujoco_mechanism import MujocoMechanism

    mj = MujocoMechanism(ref.description)
    L = ref.linkage
    mj.set_active_state(q[list(L.active_index)], dth, q[list(L.passive_index)])
    return mj


def measure(ref: Reference) -> dict[str, float]:
    """Max relative differences of MuJoCo's exact and soft accelerations from ours."""
    exact, soft = 0.0, 0.0
    for q, dth, tau in _states(ref):
        mj = _mujoco(ref, q, dth)
        ours = ref.forward(q, dth, tau)
        assert np.linalg.norm(ours) > 1e-3
        exact = max(exact, _relative(mj.exact_acceleration(tau), ours))
        soft = max(soft, _relative(mj.soft_acceleration(tau), ours))
    return {"exact": exact, "soft": soft}


def test_accelerations_agree_with_mujoco(ref):
    figures = measure(ref)
    soft_tol = TOLERANCES["mujoco_soft"] if ref.linkage.closures else SERIAL_SOFT
    assert figures["exact"] <= TOLERANCES["mujoco_exact"], figures
    assert figures["soft"] <= soft_tol, figures


def test_mujoco_joints_and_rates_are_ours(ref):
    # Every body origin (a joint) where our kinematics puts it, the loops closed in MuJoCo,
    # and MuJoCo's passive rates equal to our W th_a': the coordinate map is right.
    import mujoco

    L = ref.linkage
    for q, dth, _ in _states(ref, n=3, seed=1):
        mj = _mujoco(ref, q, dth)
        mujoco.mj_forward(mj.model, mj.data)
        ours = ref.joints(q)
        row = 0
        for chain in L.chains:
            for k, lk in enumerate(chain.links):
                xpos = mj.data.body(f"link{lk.name}").xpos[:2]
                np.testing.assert_allclose(xpos, ours[row + k], atol=1e-14)
            row += len(chain.links) + 1
        for s1, s2 in mj._closures:
            np.testing.assert_allclose(mj.data.site_xpos[s1], mj.data.site_xpos[s2], atol=1e-14)
        q_mj, dq_mj = mj.state()
        np.testing.assert_allclose(q_mj, q, atol=1e-14)
        np.testing.assert_allclose(dq_mj, ref.W(q) @ dth, rtol=1e-12, atol=1e-13)


def test_generated_five_bar_is_the_hand_written_one():
    from dataclasses import asdict

    from fivebar_smc.toolbox.dynamics.mujoco_mechanism import MujocoMechanism
    from fivebar_smc.toolbox.dynamics.mujoco_model import MujocoFiveBar
    from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters

    ref = reference("five-bar")
    params = FiveBarParameters()
    hand = MujocoFiveBar(params)
    generated = MujocoMechanism(ref.description, values=asdict(params))
    L = ref.linkage
    for q, dth, tau in _states(ref, seed=2):
        th, pas = q[list(L.active_index)], q[list(L.passive_index)]
        hand.set_active_state(th, dth, pas)
        generated.set_active_state(th, dth, pas)
        np.testing.assert_allclose(generated.data.qvel, hand.data.qvel, rtol=1e-12, atol=1e-15)
        for a, b in ((generated.exact_acceleration(tau), hand.exact_acceleration(tau)),
                     (generated.soft_acceleration(tau), hand.soft_acceleration(tau))):  # fmt: skip
            assert _relative(a, b) <= 1e-12, (a, b)
        # The ~1e-13 left in the soft solve is the passive rates' last bit (solved through
        # J T^-1 here, in MuJoCo's coordinates there) met by the stiff constraint's velocity
        # term: with the hand-written model's rates the two models compute the same bits.
        generated.data.qvel[:] = hand.data.qvel
        np.testing.assert_array_equal(generated.soft_acceleration(tau), hand.soft_acceleration(tau))
        np.testing.assert_array_equal(
            generated.exact_acceleration(tau), hand.exact_acceleration(tau)
        )
        for _ in range(5):
            generated.step()
            hand.step()
        np.testing.assert_allclose(generated.data.qpos, hand.data.qpos, rtol=0, atol=1e-12)


def test_absolute_and_relative_angles_map_forces_too():
    # The built-ins actuate only first links, where absolute = relative. An absolute-angle arm
    # with both joints actuated makes tau -> qfrc = T^T tau and ddq = T qacc matter.
    text, _ = description_text("two-link-arm")
    arm = _load(text.replace('angles = "relative"', 'angles = "absolute"'), "absolute arm")
    figures = measure(arm)
    assert figures["exact"] <= TOLERANCES["mujoco_exact"], figures
    assert figures["soft"] <= SERIAL_SOFT, figures


def test_a_serial_mechanism_has_no_constraint_and_exact_is_plain_forward():
    ref = reference("two-link-arm")
    q, dth, tau = _states(ref, n=1)[0]
    mj = _mujoco(ref, q, dth)
    assert mj.model.neq == 0
    np.testing.assert_array_equal(mj.exact_acceleration(tau), mj.soft_acceleration(tau))


def test_unknown_values_are_refused():
    from fivebar_smc.toolbox.dynamics.mujoco_mechanism import mechanism_mjcf

    with pytest.raises(ValueError, match="l9"):
        mechanism_mjcf(reference("two-link-arm").description, values={"l9": 1.0})


@pytest.mark.parametrize("name", ["two-link-arm", "five-bar"])
def test_a_model_from_its_cached_layout_is_the_one_from_its_description(name):
    # The layout is data: read back from JSON, it makes the same model (the same bits of
    # every acceleration), and the cached one is that layout, keyed by the values.
    import json

    from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
    from fivebar_smc.toolbox.dynamics.mujoco_mechanism import (
        MujocoLayout,
        MujocoMechanism,
        described_mujoco,
        mujoco_layout,
    )

    ref = reference(name)
    layout = mujoco_layout(ref.description)
    back = MujocoLayout.from_json(json.loads(json.dumps(layout.to_json())))
    assert back == layout
    cached = described_mujoco(load_mechanism(name), timestep=0.001)
    assert cached.layout == layout and cached.description is None
    L = ref.linkage
    for q, dth, tau in _states(ref, n=3, seed=2):
        pair = [MujocoMechanism(ref.description), MujocoMechanism.from_layout(back), cached]
        for mj in pair:
            mj.set_active_state(q[list(L.active_index)], dth, q[list(L.passive_index)])
        for method in ("exact_acceleration", "soft_acceleration"):
            first, *others = (getattr(mj, method)(tau) for mj in pair)
            for other in others:
                np.testing.assert_array_equal(other, first)
    heavier = {k: 2 * v for k, v in ref.description.defaults.items() if k.startswith("m")}
    other = described_mujoco(load_mechanism(name), heavier, timestep=0.001)
    assert other.values != cached.values and other.layout.xml != layout.xml
    with pytest.raises(ValueError, match="l9"):
        described_mujoco(load_mechanism(name), {"l9": 1.0})
