"""A user's control law as the text of its own module, for the tests that import a law
from the user's files (``package.module:Class``): computed torque with PD feedback, as in
``docs/controllers.md``. ``SIGNAL`` stands for the name of the sliding variable it reports
(``"s"``; another name tests the refusal).

Importable as ``user_laws``: pytest puts the folder of ``tests/conftest.py`` on the path.
"""

PD_MODULE = '''
from dataclasses import dataclass, field

import casadi as ca

from fivebar_smc.toolbox.controllers import Controller


@dataclass(frozen=True)
class PDParams:
    kp: float = 400.0
    kd: float = 40.0


@dataclass(frozen=True)
class PD(Controller):
    """Computed torque with PD feedback: u = M (ddtheta_d - kd de - kp e) - M F."""

    Params = PDParams
    params: PDParams = field(default_factory=PDParams)
    name = "pd"

    def state_sizes(self, n):
        return {}

    def control(self, c):
        v = c.ddtheta_d - self.params.kd * c.de - self.params.kp * c.e - c.model.F(c.theta, c.dtheta)
        return c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c, u, ddtheta):
        return ca.SX(0, 1), {SIGNAL: c.de + self.params.kd / 2 * c.e}
'''
