"""Symbolic derivation of planar linkages (sympy only; imports nothing else of ours).

A :class:`PlanarLinkage` is a staged object: build it from open revolute chains
and their loop closures, call :meth:`~PlanarLinkage.derive`, then read ``M``,
``C``, ``Phi_q``, ``W``, ``M_a``, ``C_a`` (immutable sympy matrices). The model
zoo gives the paper's five-bar and a two-link serial arm with its textbook
matrices.

>>> from fivebar_smc.derivation import two_link_arm
>>> two_link_arm().derive().M_a.shape
(2, 2)

Names are loaded on first use (SPEC 1), so importing the package is cheap.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "linkage": ["Chain", "Link", "NotDerivedError", "PlanarLinkage"],
        "models": [
            "FIVE_BAR_PARAMETER_NAMES",
            "TWO_LINK_PARAMETER_NAMES",
            "FiveBarKinematics",
            "five_bar",
            "five_bar_kinematics",
            "two_link_arm",
            "two_link_textbook",
        ],
        "report_data": ["derivation_report_data"],
        "description": ["MechanismDescription", "description_from_table", "parse_description"],
        "description_files": ["DescriptionError", "builtin_mechanisms", "description_text"],
    },
)
