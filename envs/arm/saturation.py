"""Joint torque limits that keep the task priorities (the arm's built-in controllers).

A physical arm's motors have torque limits. Clipping the summed torque of a
prioritised controller breaks its top task first: the clip changes every
joint's torque, and whatever no longer adds up is an error in every task.
Instead the torque is kept as a sum of levels in priority order,

    tau = tau_0 + tau_1 + ... + tau_L

(tau_0: what holds the top task, its bias and drift compensation; tau_1: the
top task's acceleration command; then each lower task's projected torque;
tau_L: the projected null-space torque N^T tau_null), and when
|tau_j| > tau_max,j for some joint the levels are scaled from the lowest up:
level k gets the largest factor alpha_k in [0, 1] for which the sum of the
levels above it (at full strength) plus alpha_k tau_k fits the limit, and
every level below k is dropped (alpha = 0). Because each lower level acts
through the null space of the levels above it, scaling it never moves a
higher task: the saturation-in-the-null-space idea of Flacco, De Luca and
Khatib (2012), at torque level (docs/theory.md §2.8). Only when tau_0 alone
exceeds the limit is it clipped, and the controller says so.

With a limit that does not bind, the torque is returned untouched: the
controllers compute it as without a limit, bit for bit.
"""

from __future__ import annotations

import numpy as np


def level_scale(rest: np.ndarray, level: np.ndarray, limit: np.ndarray) -> float:
    """The largest alpha in [0, 1] with |rest + alpha level| <= limit for
    every joint, for a ``rest`` that fits (|rest| <= limit).

    Args:
        rest: the summed torque of the levels above ``(n,)`` [N m].
        level: the level's own torque ``(n,)`` [N m].
        limit: tau_max per joint ``(n,)`` [N m].

    Returns:
        alpha in [0, 1].
    """
    alpha = 1.0
    for r, t, lim in zip(rest.tolist(), level.tolist(), limit.tolist()):
        if t > 0.0:
            alpha = min(alpha, (lim - r) / t)
        elif t < 0.0:
            alpha = min(alpha, (-lim - r) / t)
    return max(0.0, alpha)


def saturate(levels, limit: np.ndarray) -> tuple[np.ndarray, list[float], bool]:
    """The prioritised saturation of the module docstring.

    Args:
        levels: the torque levels tau_0..tau_L [N m] in priority order
            (n-vectors); tau_0 is never scaled.
        limit: tau_max per joint [N m] (> 0).

    Returns:
        ``(tau, the factors alpha_1..alpha_L, clipped)``: ``clipped`` is True
            when tau_0 alone exceeds the limit (then tau is tau_0 clipped and
            every other level dropped).
    """
    levels = [np.asarray(t, dtype=float) for t in levels]
    partial = [levels[0]]  # partial[k] = tau_0 + ... + tau_k
    for t in levels[1:]:
        partial.append(partial[-1] + t)
    scales = [1.0] * (len(levels) - 1)
    for k in range(len(levels) - 1, 0, -1):
        rest = partial[k - 1]
        if np.all(np.abs(rest) <= limit):
            a = level_scale(rest, levels[k], limit)
            scales[k - 1] = a
            # the clip only removes the rounding of rest + a level at the bound
            return np.clip(rest + a * levels[k], -limit, limit), scales, False
        scales[k - 1] = 0.0
    return np.clip(levels[0], -limit, limit), scales, True
