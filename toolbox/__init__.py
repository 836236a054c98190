"""The numeric toolbox: generated dynamics, controllers, simulation and interop.

Layers, in data-flow order (each imports only those before it):

``storage``
    atomic writes, the on-disk cache, in-process memo tables, provenance stamps;
``dynamics``
    sympy → CasADi, the generated functions, the five-bar model and its
    parameters, C export, the MuJoCo model, the checks;
``controllers``
    the control laws and the model interface they need;
``sim``
    scenarios (with their sampling, sensors and actuators), trajectories, plants, the
    continuous and the sampled-data closed loops, rollouts (compiled C or CasADi's
    virtual machine), results, experiments and sweeps;
``interop``
    python-control systems, an independent NumPy loop, the deployable C controller;
``app``
    the command line, reports, figures and benchmarks (imported by no one; one run's
    figure, ``plot_result``, is re-exported here by name).

What a user scripts with is re-exported here and loaded on first use (SPEC 1):

>>> from fivebar_smc.toolbox import make_controller, run_experiment
>>> float(run_experiment(make_controller("smc"), "nominal", duration=0.05).t[-1])
0.05
"""

import lazy_loader as _lazy

_lazy_getattr, __dir__, _names = _lazy.attach(
    __name__,
    submod_attrs={
        "errors": [
            "ComputationError",
            "FivebarError",
            "InputError",
            "SimulationDivergedError",
            "SingularConfigurationError",
            "TheoryWarning",
            "TrajectoryError",
            "UnreachableConfigurationError",
        ],
        "storage.memo": ["cache_info", "clear_caches"],
        "dynamics.model": [
            "SINGULARITY_TOLERANCE",
            "FiveBarModel",
            "MechanismModel",
            "load_functions",
        ],
        "dynamics.mechanism": [
            "BUILTIN_MECHANISMS",
            "Implementation",
            "Mechanism",
            "load_mechanism",
        ],
        "dynamics.mechanism_record": ["MechanismRecord"],
        "dynamics.mechanism_functions": ["mechanism_functions"],
        "dynamics.parameters": ["FiveBarParameters"],
        "dynamics.functions": ["five_bar_functions", "serial_functions"],
        "dynamics.signatures": ["SIGNATURES"],
        "dynamics.c_export": ["export_c"],
        "controllers.adaptation": ["Adaptation"],
        "controllers": [
            "CONTROLLERS",
            "CTC",
            "CTCParams",
            "IFOTSMC",
            "SMC",
            "TSMC",
            "ControlContext",
            "ControlModel",
            "Controller",
            "IFOTSMCModel",
            "IFOTSMCModelParams",
            "IFOTSMCParams",
            "RBFNetwork",
            "SMCParams",
            "STA",
            "STAParams",
            "TSMCParams",
            "controller_classes",
            "for_joints",
            "make_controller",
        ],
        "sim.scenario": [
            "BUILTIN",
            "Disturbance",
            "Friction",
            "Scenario",
            "load_scenario",
            "scenario_from_toml",
        ],
        "sim.joint_trajectory": ["JointTrajectory", "circle_trajectory", "desired_path"],
        "sim.desired_path": ["Circle", "Trajectory"],
        "sim.plant": [
            "Plant",
            "five_bar_control_model",
            "five_bar_plant",
            "mechanism_plant",
            "mechanism_control_model",
        ],
        "sim.run_setup": ["RunSetup", "run_setup"],
        "sim.closed_loop": ["ClosedLoop", "build_closed_loop"],
        "sim.hardware": ["ESTIMATORS", "Actuator", "Hardware", "Sampling", "Sensors"],
        "sim.sampled_loop": ["SampledLoop", "build_sampled_loop"],
        "sim.integration": ["BACKENDS", "INTEGRATORS", "Integration"],
        "sim.simulation": ["simulate"],
        "sim.result": ["SimulationResult"],
        "sim.experiment": ["rerun", "run_batch", "run_experiment"],
        "studies.sweep": ["SweepResult", "run_sweep"],
        "studies.tuning": ["TuningResult", "TuningSettings", "tune"],
        "studies.sensitivity": ["Sensitivity", "sensitivity"],
        "controllers.gains": ["GainRange", "search_space"],
        "controllers.settings": ["parameter_table", "parse_settings"],
        "interop.python_control": ["closed_loop_iosystem"],
        "interop.c_controller": ["ExportedController", "export_controller"],
        # Figures are the app's (nothing below it imports matplotlib); one run's is public.
        "app.figures": ["plot_result"],
    },
)
__all__ = ["__version__", *_names]


def __getattr__(name: str) -> object:
    # The version is read from the installed metadata on first use: importlib.metadata costs
    # more than the rest of a ``--help``, which never asks for it.
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("fivebar-smc")
        except PackageNotFoundError:  # a source tree that was never installed
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    return _lazy_getattr(name)
