"""Our own: :meth:`ttrobot.physics.bounce.TableBounce.apply_scalar`'s table bounce compiled with numba (same floats).

The launcher's aim (``physics/shooting.py``) bounces ~1000 trial balls a throw; in Python floats one bounce costs
~1.6 µs, most of it ``np.hypot`` on two floats and the arithmetic's boxing. This kernel runs the same operations in
the same order on IEEE doubles (no fastmath: no reassociation, no fused multiply-adds); its ``math.hypot`` is the C
library's ``hypot``, which ``np.hypot`` calls too. :meth:`~ttrobot.physics.bounce.TableBounce.apply_scalar_py` is
the readable reference; ``tests/physics/test_bounce.py`` holds the two equal bit for bit.
"""

from __future__ import annotations

import math

import numba


@numba.njit(cache=True)
def bounce_floats(vx: float, vy: float, vz: float, wx: float, wy: float, wz: float, r: float, mu: float, e: float,
                  kappa: float, rolling_cap: bool) -> tuple[float, float, float, float, float, float]:  # pragma: no cover
    """Velocity and spin after the table's bounce (the reference's docstring); ``mu``, ``e``: the table's friction and
    restitution, ``kappa``: 1 + m r^2 / I."""
    ux = vx - r * wy
    uy = vy + r * wx
    u = math.hypot(ux, uy)
    slide = mu * (1.0 + e) * abs(vz)
    b = u / kappa if rolling_cap else u
    if slide != slide or b != b:  # np.minimum: NaN if either is
        mag = math.nan
    else:
        mag = slide if slide <= b else b
    scale = mag / u if u > 0.0 else 0.0
    jx, jy = -scale * ux, -scale * uy
    k = (kappa - 1.0) / r
    return vx + jx, vy + jy, -e * vz, wx + k * jy, wy - k * jx, wz
