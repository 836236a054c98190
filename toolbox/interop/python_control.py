"""The plant and the controllers as python-control ``NonlinearIOSystem`` objects.

For users who build their own block diagrams with python-control. Signals are
named: the plant takes ``tau1..n`` and gives ``theta1..n``, ``dtheta1..n`` (no
feedthrough); an acceleration sensor, a static system, gives ``ddtheta1..n``
from the plant state and ``tau`` (the full-order surfaces need it); a
controller takes ``theta``, ``dtheta``, ``ddtheta`` and gives ``u1..n``. The
controller's torque depends on its states, ``theta`` and ``dtheta`` only, so the
sensor's feedthrough of ``tau`` makes no algebraic loop. (The sensor is a block
of its own because python-control resolves feedthrough by at most n + 1 passes
over n systems, one pass short for a plant with feedthrough feeding itself
through a controller.)

The right-hand sides are the same CasADi expressions the simulator integrates,
evaluated numerically; only the integration is python-control's.
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np

from ..controllers.base import Controller
from ..controllers.model import ControlModel
from ..sim.closed_loop import sampled_controller
from ..sim.joint_trajectory import JointTrajectory
from ..sim.plant import Plant


def _names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}{i + 1}" for i in range(n)]


def _acceleration(plant: Plant) -> ca.Function:
    n = plant.n
    t, x, tau = ca.SX.sym("t"), ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n)
    acc = plant.acceleration(t, x[:n], x[n:], tau)
    return ca.Function(
        "plant_acc", [t, x, tau], [ca.substitute(acc, plant.parameters, ca.DM(plant.values))]
    )


def plant_iosystem(plant: Plant, name: str = "plant") -> control.NonlinearIOSystem:
    """The plant: inputs ``tau``, states and outputs ``theta``, ``dtheta``."""
    n, f = plant.n, _acceleration(plant)

    def update(t_, x_, u_, params=None):
        return np.concatenate([x_[n:], np.array(f(t_, x_, u_)).ravel()])

    return control.nlsys(
        update, lambda t_, x_, u_, params=None: x_, name=name, inputs=_names("tau", n),
        states=_names("theta", n) + _names("dtheta", n), outputs=_names("theta", n) + _names("dtheta", n),
    )  # fmt: skip


def acceleration_sensor_iosystem(plant: Plant, name: str = "sensor") -> control.NonlinearIOSystem:
    """Static system: inputs ``theta``, ``dtheta``, ``tau``; outputs the plant's ``ddtheta``."""
    n, f = plant.n, _acceleration(plant)

    def output(t_, x_, u_, params=None):
        return np.array(f(t_, u_[: 2 * n], u_[2 * n :])).ravel()

    return control.nlsys(
        None, output, name=name,
        inputs=_names("theta", n) + _names("dtheta", n) + _names("tau", n), outputs=_names("ddtheta", n),
    )  # fmt: skip


def controller_iosystem(
    controller: Controller,
    model: ControlModel,
    trajectory: JointTrajectory,
    n: int,
    name: str = "controller",
) -> control.NonlinearIOSystem:
    """A controller: inputs ``theta``, ``dtheta``, ``ddtheta``; states its own; outputs ``u``."""
    sizes = controller.state_sizes(n)
    sc = sampled_controller(controller, model, trajectory, n)
    state_names = [f"{k}[{i}]" for k, size in sizes.items() for i in range(size)]

    def update(t_, z_, y_, params=None):
        return np.array(sc.rates(t_, y_[: 2 * n], z_, y_[2 * n :])[0]).ravel()

    def output(t_, z_, y_, params=None):
        return np.array(sc.u(t_, y_[: 2 * n], z_)).ravel()

    return control.nlsys(
        update, output, name=name, states=state_names,
        inputs=_names("theta", n) + _names("dtheta", n) + _names("ddtheta", n), outputs=_names("u", n),
    )  # fmt: skip


def closed_loop_iosystem(
    plant: Plant, controller: Controller, model: ControlModel, *, trajectory: JointTrajectory
) -> control.InterconnectedSystem:
    """Plant, acceleration sensor and controller connected by signal name.

    Outputs ``theta``, ``dtheta`` and ``u``; the state is ``(theta, dtheta,
    controller states)``, as in our simulator.

    Parameters
    ----------
    plant : Plant
        The true dynamics.
    controller : Controller
        The control law.
    model : ControlModel
        What the controller believes about the plant.
    trajectory : JointTrajectory
        The desired path.

    Returns
    -------
    control.InterconnectedSystem
    """
    n = plant.n
    systems = [plant_iosystem(plant), acceleration_sensor_iosystem(plant),
               controller_iosystem(controller, model, trajectory, n)]  # fmt: skip
    measured = _names("theta", n) + _names("dtheta", n)
    connections = [
        [f"{dest}.{s}", f"plant.{s}"] for s in measured for dest in ("sensor", "controller")
    ]
    connections += [[f"controller.{s}", f"sensor.{s}"] for s in _names("ddtheta", n)]
    connections += [
        [f"{dest}.tau{i + 1}", f"controller.u{i + 1}"]
        for i in range(n)
        for dest in ("plant", "sensor")
    ]
    outlist = [f"plant.{s}" for s in measured] + [f"controller.u{i + 1}" for i in range(n)]
    return control.interconnect(
        systems, connections=connections, inplist=[], outlist=outlist, name="closed_loop",
        outputs=measured + _names("u", n),
    )  # fmt: skip
