"""The C^3 septic smoothstep S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7, shared by every smooth blend and fade.

Its first three derivatives vanish at u = 0 and u = 1, so anything blended or faded with it keeps
x, v, a and jerk continuous. (The safety runtime has a compiled copy of 1 - S for the loop.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

MAX_ORDER = 3  # highest derivative served

# S(u) and its derivatives as polynomial coefficients, lowest power first.
_SMOOTHSTEP = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
_SMOOTHSTEP_DERIVS = [_SMOOTHSTEP.deriv(m) for m in range(MAX_ORDER + 1)]


def smoothstep(u: ArrayLike, order: int = 0) -> NDArray[np.float64]:
    """d^order S / du^order, elementwise; S = 0 for u <= 0 and 1 for u >= 1 (derivatives 0 outside)."""
    if not 0 <= order <= MAX_ORDER:
        raise ValueError(f"order must be 0..{MAX_ORDER}")
    uu = np.asarray(u, dtype=float)
    inside = (uu > 0.0) & (uu < 1.0)
    out = np.where(uu >= 1.0, 1.0 if order == 0 else 0.0, 0.0)
    out = np.where(inside, _SMOOTHSTEP_DERIVS[order](np.clip(uu, 0.0, 1.0)), out)
    return np.asarray(out, dtype=float)
