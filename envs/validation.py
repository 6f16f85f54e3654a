"""Checks of env keyword arguments, shared by the envs.

Each raises ``ValueError`` naming the env, the keyword and the bad value;
booleans are refused where a number is expected (``True`` is not 1 N).
"""

from __future__ import annotations

import math


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def finite(env: str, name: str, value) -> float:
    """A finite number (not a boolean)."""
    if not _is_number(value):
        raise ValueError(f"{env}: {name} must be a finite number, got {value!r}")
    return float(value)


def positive(env: str, name: str, value, hi: float | None = None) -> float:
    """A finite number > 0 (and <= ``hi`` if given)."""
    if not (_is_number(value) and value > 0 and (hi is None or value <= hi)):
        bound = "" if hi is None else f" <= {hi:g}"
        raise ValueError(f"{env}: {name} must be a positive number{bound}, got {value!r}")
    return float(value)


def nonneg(env: str, name: str, value, hi: float | None = None) -> float:
    """A finite number >= 0 (and <= ``hi`` if given)."""
    if not (_is_number(value) and value >= 0 and (hi is None or value <= hi)):
        bound = "" if hi is None else f" and <= {hi:g}"
        raise ValueError(f"{env}: {name} must be a number >= 0{bound}, got {value!r}")
    return float(value)


def within(env: str, name: str, values, lo: float, hi: float, unit: str) -> None:
    """Every entry of the already-validated ``values`` in [lo, hi] (a
    documented range: outside it MuJoCo's compiler or float64 overflows)."""
    for v in values:
        if not lo <= v <= hi:
            raise ValueError(f"{env}: {name} must be in [{lo:g}, {hi:g}] {unit}, got {values!r}")


def per_item(env: str, name: str, value, n: int, item: str, allow_zero: bool = False):
    """A scalar or ``n`` values (one per ``item``), each > 0 (>= 0 with
    ``allow_zero``) -> tuple of n floats."""
    if isinstance(value, (int, float)):
        vals = (value,) * n
    else:
        try:
            vals = tuple(value)
        except TypeError:
            vals = (value,)
    if len(vals) != n:
        raise ValueError(f"{env}: {name} needs {n} values (one per {item}), got {value!r}")
    for v in vals:
        if not _is_number(v) or v < 0 or (v == 0 and not allow_zero):
            raise ValueError(f"{env}: {name} must be {'>= 0' if allow_zero else 'positive'} "
                             f"numbers, got {value!r}")
    return tuple(float(v) for v in vals)


def value_range(env: str, name: str, value, lo_limit: float = -math.inf,
                hi_limit: float = math.inf, unit: str = "") -> tuple[float, float]:
    """A finite (low, high) pair with low <= high (inside [lo_limit, hi_limit])."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{env}: {name} must be a (low, high) pair, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{env}: {name} must satisfy low <= high, got {value!r}")
    if not (lo_limit <= lo and hi <= hi_limit):
        raise ValueError(f"{env}: {name} must lie in [{lo_limit:g}, {hi_limit:g}] {unit}, "
                         f"got {value!r}")
    return lo, hi


#: Largest action bound (tau_max, |thrust_limits|) [N m or N]: beyond it the
#: squared action of the torque/thrust reward term can overflow float64.
MAX_ACTION = 1e12
#: Largest reward weight: with MuJoCo's own state bound (|qpos|, |qvel| <=
#: 1e10, beyond which it flags the step as diverged) every reward term stays
#: finite.
MAX_WEIGHT = 1e6
#: Documented ranges of the links of the planar arms [m] and [kg]: outside
#: them MuJoCo refuses the inertias (too small) or the kinematics loses the
#: precision the reset's 1e-8 m tolerance needs (too large).
LINK_LENGTH_RANGE = (0.01, 100.0)
LINK_MASS_RANGE = (0.001, 1000.0)
