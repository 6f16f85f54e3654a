"""The two element types of the per-step math that each env writes once.

An env module's observation function is written per element: each quantity
is a Python list with one item per coordinate (a joint, an axis), and an
item is either a Python float (the single env) or an ``(N,)`` column of
the native batch's N worlds. The elementwise operators ``+ - *`` give the
same IEEE result on both, so the single env and world i of the batch agree
bit for bit by construction; what differs is collected here: how a list of
items becomes the observation array, and the few functions that are not
operators (``sqrt``, ``acos``).

Python floats keep the single env fast at these sizes (a numpy call costs
about a microsecond, a float operation a few tens of nanoseconds); the
batch pays the per-call cost once per coordinate, for all worlds.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np


class Elements(NamedTuple):
    """How the per-element math handles one kind of item."""

    #: a list of items -> the array: ``(k,)`` of floats, or ``(N, k)`` of columns
    pack: Callable
    #: the square root of an item
    sqrt: Callable
    #: arccos of an item clipped to [-1, 1] [rad]
    acos: Callable
    #: e to the power of an item
    exp: Callable
    #: the smaller of an item and a float
    minimum: Callable
    #: whether an item is > 0 and < inf (a bool, or a column of bools)
    positive_finite: Callable
    #: ``where(cond, a, b)``: a where cond holds, else b (both evaluated)
    where: Callable
    #: ``scaled(factors, items)``: the list of s_i * x_i + 0.0 (constant floats
    #: s_i; the + 0.0 turns -0.0 into +0.0), one array operation for columns
    scaled: Callable


def _acos_float(c: float) -> float:
    return math.acos(max(-1.0, min(1.0, c)))


def _acos_columns(c: np.ndarray) -> np.ndarray:
    # math.acos world by world, the single env's function: np.arccos is not
    # libm's on every CPU (on AVX-512 machines numpy takes a vectorised
    # implementation that differs in the last bit for about 10 % of inputs).
    # The clip is np.clip's values (max, then min), without its dispatch cost.
    clipped = np.minimum(np.maximum(c, -1.0), 1.0)
    return np.array([math.acos(x) for x in clipped.tolist()])


def _exp_columns(x: np.ndarray) -> np.ndarray:
    # math.exp world by world, the single env's function (np.exp, like
    # np.arccos, may take a vectorised implementation with other last bits)
    return np.array([math.exp(v) for v in x.tolist()])


def _positive_finite_float(x: float) -> bool:
    return 0.0 < x < math.inf


def _positive_finite_columns(x: np.ndarray) -> np.ndarray:
    return (x > 0.0) & (x < math.inf)


def _where_float(cond: bool, a, b):
    return a if cond else b


def _scaled_floats(factors, items) -> list:
    return [f * x + 0.0 for f, x in zip(factors, items)]


def _scaled_columns(factors, items) -> list:
    # the same IEEE operations per entry as the floats' version, in three calls
    return list(np.asarray(factors)[:, None] * np.array(items) + 0.0)


def _stack(items: list) -> np.ndarray:
    # np.stack(items, 1)'s values, without its per-item Python checks
    return np.array(items).T.copy()


#: the single env's items: Python floats
FLOATS = Elements(
    pack=np.array,
    sqrt=math.sqrt,
    acos=_acos_float,
    exp=math.exp,
    minimum=min,
    positive_finite=_positive_finite_float,
    where=_where_float,
    scaled=_scaled_floats,
)
#: the native batch's items: one ``(N,)`` column per coordinate
COLUMNS = Elements(
    pack=_stack,
    sqrt=np.sqrt,
    acos=_acos_columns,
    exp=_exp_columns,
    minimum=np.minimum,
    positive_finite=_positive_finite_columns,
    where=np.where,
    scaled=_scaled_columns,
)


def precision_term(precision, err_sq, el: Elements):
    """w exp(-err_sq / s^2) of ``precision = (w, s)`` (an env's precision
    term, :func:`ctrlgym.envs.options.precision_options`), on a float or a
    column of worlds (``el.exp``: the same bits on both).

    Args:
        precision: ``(w, s)`` [-, the error's unit].
        err_sq: the squared error norm, a float or ``(N,)``.
        el: the items' kind (:data:`FLOATS` or :data:`COLUMNS`).

    Returns:
        The term, of ``err_sq``'s kind.
    """
    w, scale = precision
    return w * el.exp(-err_sq / (scale * scale))


def sum_sq(items: list):
    """sum_i x_i^2, added in order from 0.0 (a float, or a column: the same
    operations on both; the single env's :func:`ctrlgym.envs.base.dot` of x
    with itself).

    Args:
        items: the x_i, floats or ``(N,)`` columns (at least one).

    Returns:
        The sum, of the items' kind.
    """
    s = 0.0
    for x in items:
        s = s + x * x
    return s
