"""The laws the report compares, each as ``(label, controller name, surface)``."""

from __future__ import annotations

#: The paper's method and baselines, in the report's order: the runs of its main tables.
PAPER_LAWS = [
    ("IFOTSMC printed", "ifotsmc", "printed"),
    ("IFOTSMC full-order", "ifotsmc", "full-order"),
    ("RBFNN-SMC", "smc", None),
    ("RBFNN-TSMC", "tsmc", None),
    ("IFOTSMC model-based", "ifotsmc-model", "full-order"),
]
#: The paper's laws and two modern baselines outside the paper (super-twisting, computed
#: torque): the laws of the real-robot matrix, the tuned comparison and the long horizons.
ALL_LAWS = [*PAPER_LAWS, ("STA", "sta", None), ("CTC", "ctc", None)]
