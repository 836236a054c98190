"""Physical parameters of the five-bar (DESIGN §3, the paper's Table 1)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class FiveBarParameters:
    """Lengths (m), centre-of-mass distances (m), masses (kg) and inertias (kg m^2).

    ``r*`` is the distance of a link's centre of mass from its proximal joint,
    ``Iz*`` the moment of inertia about the centre of mass. The defaults are the
    true plant of the paper's Table 1.

    Link ``ij`` is link ``j`` of arm ``i``: ``11`` and ``21`` are the proximal
    links A1 B1 and A2 B2, driven at the base joints A1 and A2; ``12`` and ``22``
    the distal links B1 P and B2 P, which meet at the end-effector P (see
    :func:`fivebar_smc.derivation.models.five_bar`).

    Attributes
    ----------
    l0 : float
        Distance between the base joints A1 and A2 (m); 0.132.
    l11, l21 : float
        Lengths of the proximal links (m); 0.102 each.
    l12, l22 : float
        Lengths of the distal links (m); 0.18 each.
    r11, r21 : float
        Centre-of-mass distances of the proximal links from A1 and A2 (m); 0.05 and 0.055.
    r12, r22 : float
        Centre-of-mass distances of the distal links from B1 and B2 (m); 0.09 each.
    m11, m21 : float
        Masses of the proximal links (kg); 0.8 and 0.78.
    m12, m22 : float
        Masses of the distal links (kg); 1.17 and 1.2.
    Iz11, Iz21 : float
        Moments of inertia of the proximal links about their centres of mass
        (kg m²); 0.0027 and 0.0031.
    Iz12, Iz22 : float
        Moments of inertia of the distal links about their centres of mass
        (kg m²); 0.0013 each.

    Raises
    ------
    InputError
        A value that is not a finite number > 0, or a centre of mass beyond the
        end of its link (``r > l``).
    """

    l0: float = 0.132
    l11: float = 0.102
    l12: float = 0.18
    l21: float = 0.102
    l22: float = 0.18
    r11: float = 0.05
    r12: float = 0.09
    r21: float = 0.055
    r22: float = 0.09
    m11: float = 0.8
    m12: float = 1.17
    m21: float = 0.78
    m22: float = 1.2
    Iz11: float = 0.0027
    Iz12: float = 0.0013
    Iz21: float = 0.0031
    Iz22: float = 0.0013

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise InputError(f"parameter {f.name}={v!r}: must be a finite number > 0")
        for link in ("11", "12", "21", "22"):
            r, length = getattr(self, f"r{link}"), getattr(self, f"l{link}")
            if r > length:
                raise InputError(
                    f"parameter r{link}={r!r}: the centre of mass must lie on the link, "
                    f"0 < r{link} <= l{link}={length!r}"
                )

    def vector(self) -> np.ndarray:
        """The parameters in the order of ``FIVE_BAR_PARAMETER_NAMES``, shape (17,)."""
        # The fields are declared in that order (tested), so reading a scenario needs no
        # sympy, which the derivation's module loads.
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=float)

    def with_com_scale(self, scale: float) -> FiveBarParameters:
        """A copy with every centre-of-mass distance multiplied by ``scale``.

        The paper's controllers use ``scale = 0.9`` (r_hat = 0.9 r).
        """
        if not isinstance(scale, int | float) or not math.isfinite(scale) or scale <= 0:
            raise InputError(f"r-scale {scale!r}: must be a finite number > 0")
        return replace(self, **{n: getattr(self, n) * scale for n in ("r11", "r12", "r21", "r22")})

    def as_dict(self) -> dict[str, float]:
        """Parameter names and values."""
        return asdict(self)
