"""Metrics of a closed-loop run: tracking, chattering, reaching, Lyapunov decay, stability,
actuator usage, and the objectives and budgets of gain tuning.

Every metric takes a result object (anything with the attributes it reads:
``t``, ``u``, ``s``, ``e`` …, such as ``SimulationResult`` or the
:class:`SavedSignals` of a saved file) or plain arrays by keyword, and returns
named figures. Nothing here imports the simulator.

Bad data end in one :class:`SignalError` (a ``ValueError``) with a one-line message
naming the value: non-finite samples, time that does not increase strictly, lengths that
differ, too few samples, an empty window, an option out of range, unevenly spaced samples
for a spectrum. A figure the data cannot give is None ("not measured"), never a default
that reads as a verdict.

>>> import numpy as np
>>> from fivebar_smc.analysis import total_variation
>>> total_variation(np.array([[0.0], [1.0], [0.5]])).tolist()
[1.5]

Names are loaded on first use (SPEC 1), so importing the package is cheap.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "actuation": ["ActuatorUsage", "actuator_usage"],
        "chatter": [
            "Chattering",
            "chattering",
            "dominant_oscillation",
            "high_frequency_fraction",
            "power_spectrum",
            "total_variation",
        ],
        "logs": ["Channel", "LogSignals", "load_log", "mapping_from_table", "parse_map"],
        "lyapunov": ["LyapunovDecay", "lyapunov_decay"],
        "objectives": ["OBJECTIVES", "feasible", "tuning_figures"],
        "reaching": ["REACH_THRESHOLD", "band_threshold", "reaching_time"],
        "saved": ["SavedResultError", "SavedSignals", "load_saved"],
        "signals": ["SignalError"],
        "stability": [
            "SlidingDynamics",
            "controller_surfaces",
            "routh_hurwitz",
            "sliding_dynamics",
        ],
        "summary": ["summarize", "recorded_usage"],
        "tracking": [
            "TRACKING_TUBE_RAD",
            "WINDOWS",
            "WindowErrors",
            "tracking_errors",
            "tracking_lost_at",
            "tracking_windows",
        ],
    },
)
