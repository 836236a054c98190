"""The radial-basis-function network shared by every controller ((15)-(16), DESIGN §5)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class RBFNetwork:
    """Gaussian hidden layer ``Psi_j(z) = exp(-|z - c_j|^2 / (2 d^2))``.

    The paper states neither centres nor widths; our defaults: ``nodes`` centres
    evenly spaced on ``[-centre_span, centre_span]`` in every input, width ``d``.
    The weights ``theta_hat`` (nodes x outputs) are controller states.

    Parameters
    ----------
    inputs : int
        Input size, >= 1; 10 for ``z = (e, de, theta_d, dtheta_d, ddtheta_d)`` of two
        joints (the paper's ten input neurons).
    nodes : int
        Hidden nodes ``m``, >= 1 (the paper: 7).
    centre_span : float
        Half-width of the interval of centres, >= 0, in the units of ``z``'s
        entries (rad, rad/s, rad/s²); 1.5. A single node is centred at 0.
    width : float
        ``d`` > 0, shared by every node, in the same units; 3.0. The paper's (16)
        divides by ``d_l^2``: its ``d_l`` is ``sqrt(2)`` times this ``width``.

    Raises
    ------
    InputError
        ``inputs`` or ``nodes`` not a whole number >= 1, ``width`` not a finite
        number > 0, or ``centre_span`` not a finite number >= 0.
    """

    inputs: int = 10
    nodes: int = 7
    centre_span: float = 1.5
    width: float = 3.0

    def __post_init__(self) -> None:
        for key in ("inputs", "nodes"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"rbf: {key}={v!r}: must be a whole number >= 1")
        if not (np.isfinite(self.width) and self.width > 0):
            raise InputError(f"rbf: width={self.width!r}: must be a finite number > 0")
        if not (np.isfinite(self.centre_span) and self.centre_span >= 0):
            raise InputError(f"rbf: centre_span={self.centre_span!r}: must be a finite number >= 0")

    def centres(self) -> np.ndarray:
        """Centres, shape (nodes, inputs)."""
        line = (
            np.linspace(-self.centre_span, self.centre_span, self.nodes)
            if self.nodes > 1
            else np.zeros(1)
        )
        return np.repeat(line[:, None], self.inputs, axis=1)

    def activations(self, z: ca.SX) -> ca.SX:
        """``Psi(z)``, shape (nodes,).

        Every node's centre is one value ``c_j`` in every input, so
        ``|z - c_j|^2 = |z|^2 - 2 c_j sum(z) + n c_j^2``: two reductions of ``z`` shared by
        the nodes instead of ``nodes x inputs`` differences and squares (DESIGN §5).

        The centres are evenly spaced (``c_j = c_a + k h`` about the middle node ``a``), so
        each exponent is a quadratic in ``k`` and neighbouring nodes differ by a factor
        ``Psi_(a+k) = Psi_(a+k-1) A G_k`` (``Psi_(a-k) = Psi_(a-k+1) G_k / A`` below), with
        ``A = exp(beta(z))`` and ``G_k`` constants: two ``exp`` a call instead of one per node,
        equal to them to rounding. The ratio's exponent is held within +-700 so neither
        ``A`` nor ``1 / A`` overflows; where that bound acts, every node is below 1e-270.
        Where a node far from the middle could matter while the middle one underflows
        (:meth:`shares_exponentials` false: centres wide against the width), every node
        takes its own ``exp``.
        """
        line = self.centres()[:, 0]
        scale = -1.0 / (2 * self.width**2)
        squares, total, n = ca.sumsqr(z), ca.sum1(z), z.numel()
        if not self.shares_exponentials():
            return ca.vertcat(
                *[ca.exp(scale * (squares - 2 * c * total + n * c * c)) for c in map(float, line)]
            )
        a = len(line) // 2
        centre, h = float(line[a]), float(line[1] - line[0])
        psi = {a: ca.exp(scale * (squares - 2 * centre * total + n * centre * centre))}
        beta = ca.fmin(ca.fmax(scale * (2 * n * centre * h - 2 * h * total), -700.0), 700.0)
        up = ca.exp(beta)
        down = 1 / up
        for k in range(1, max(a, len(line) - 1 - a) + 1):
            g = float(np.exp(scale * n * h * h * (2 * k - 1)))
            if a + k < len(line):
                psi[a + k] = psi[a + k - 1] * (up * g)
            if a - k >= 0:
                psi[a - k] = psi[a - k + 1] * (down * g)
        return ca.vertcat(*[psi[j] for j in range(len(line))])

    def shares_exponentials(self) -> bool:
        """Whether :meth:`activations` builds the nodes from two ``exp``: more than one node,
        and centres narrow enough against the width (``sigma = sqrt(inputs / (2 d^2)) span
        <= 5``; the paper's network: 1.12) that wherever a node exceeds 1e-30 the middle node
        stays above 1e-77, a normal number with all its digits, and that the bound on the
        ratio acts only where every node is below exp(-(175 / sigma - 2 sigma)^2) <= 1e-270."""
        return self.nodes > 1 and np.sqrt(self.inputs / (2 * self.width**2)) * self.centre_span <= 5

    def weights(self, flat: ca.SX, outputs: int) -> ca.SX:
        """The weight matrix ``theta_hat`` (nodes x outputs) from its column-major state vector."""
        return ca.reshape(flat, self.nodes, outputs)

    def output(self, flat: ca.SX, z: ca.SX, outputs: int) -> ca.SX:
        """``theta_hat^T Psi(z)``, shape (outputs,)."""
        return self.weights(flat, outputs).T @ self.activations(z)

    def weight_rate(self, z: ca.SX, s: ca.SX, kappa: float) -> ca.SX:
        """The adaptive law ``theta_hat_dot = kappa^-1 Psi s^T`` (26), column-major."""
        return ca.vec(self.activations(z) @ s.T / kappa)


def network_input(
    theta_e: ca.SX, dtheta_e: ca.SX, theta_d: ca.SX, dtheta_d: ca.SX, ddtheta_d: ca.SX
) -> ca.SX:
    """The network's input ``z = (e, de, theta_d, dtheta_d, ddtheta_d)``."""
    return ca.vertcat(theta_e, dtheta_e, theta_d, dtheta_d, ddtheta_d)
