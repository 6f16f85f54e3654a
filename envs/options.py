"""Keyword options of the envs, declared once: name, default, unit, range, doc.

An env class lists its options as :class:`Option` s (``OPTIONS``); from that
one declaration come

- the validation of ``gym.make(id, **kwargs)`` (:func:`resolve`): unknown
  keywords and bad values raise ``ValueError`` naming the env, the keyword
  and the value;
- the constructor's signature (``inspect.signature(EnvClass)``) and the
  keyword table of its docstring (:func:`docstring_table`);
- the documentation's keyword tables (docs/envs.md; :func:`markdown_table`,
  compared with it by ``tests/test_docs.py``).

Numbers may be any real scalar, Python or numpy (``np.float32(10)``,
``np.int64(3)``: what sweep tools hand out); booleans are never numbers
(``True`` is not 1 N). A check returns the value in its canonical form
(``float``, ``int``, tuple of floats).

Checks that relate several keywords (a target inside the reach, a step that
resolves a stiffness) belong to the env's ``_configure`` hook.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
from collections.abc import Callable

import numpy as np

#: Largest action bound (tau_max, |thrust_limits|) [N m or N]: beyond it the
#: squared action of the torque/thrust reward term can overflow float64.
MAX_ACTION = 1e12
#: Largest reward weight: with MuJoCo's own state bound (|qpos|, |qvel| <=
#: 1e10, beyond which it flags the step as diverged) every reward term stays
#: finite.
MAX_WEIGHT = 1e6
#: the range of a precision term's width s (the FJR's [rad], the multirotors'
#: [m]): below it s^2 leaves float64's normal range and the term's exponent
#: divides by zero
PRECISION_SCALE_RANGE = (1e-6, 1e3)
#: Documented ranges of the links of the planar arms [m] and [kg]: outside
#: them MuJoCo refuses the inertias (too small) or the kinematics loses the
#: precision the reset's 1e-8 m tolerance needs (too large).
LINK_LENGTH_RANGE = (0.01, 100.0)
LINK_MASS_RANGE = (0.001, 1000.0)
#: Largest observation noise standard deviation (in each slice's units):
#: a draw of it stays far inside float64 (1e308 overflowed to inf).
MAX_NOISE_STD = 1e6


def is_real(v) -> bool:
    """A finite real scalar, Python or numpy, and not a boolean.

    Args:
        v: any value.

    Returns:
        Whether it is one.
    """
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and math.isfinite(v)


def field_number(where, key, v, positive=False) -> float:
    """The entry ``key`` of a keyword's mapping (a task of ``task_stack``, a
    ``push``) as a float: a finite real (> 0 with ``positive``).

    Args:
        where: the keyword (or its entry) the error message names.
        key: the entry's key.
        v: its value.
        positive: whether it must be > 0.

    Returns:
        ``float(v)``.

    Raises:
        ValueError: naming ``where``, the key and the value, otherwise.
    """
    if not is_real(v) or (positive and v <= 0):
        raise ValueError(
            f"{where}: {key} must be a finite number{' > 0' if positive else ''}, got {v!r}"
        )
    return float(v)


def field_numbers(where, key, v, size) -> tuple[float, ...]:
    """The entry ``key`` as ``size`` finite reals (:func:`field_number`).

    Args:
        where: the keyword (or its entry) the error message names.
        key: the entry's key.
        v: its value, an iterable.
        size: the number of entries it must have.

    Returns:
        A tuple of ``size`` floats.

    Raises:
        ValueError: naming ``where``, the key and the value, for anything else.
    """
    try:
        vals = tuple(v)
    except TypeError:
        raise ValueError(f"{where}: {key} must be {size} numbers, got {v!r}") from None
    if len(vals) != size:
        raise ValueError(f"{where}: {key} must be {size} numbers, got {v!r}")
    return tuple(field_number(where, key, x) for x in vals)


def is_int(v) -> bool:
    """An integer scalar, Python or numpy, and not a boolean.

    Args:
        v: any value.

    Returns:
        Whether it is one.
    """
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


# --- checks: (env, name, value) -> canonical value ------------------------------


@dataclasses.dataclass(frozen=True)
class Check:
    """A value check and the range it documents (``text``, e.g. "> 0")."""

    fn: Callable[..., object]  # (env, name, value, n=None) -> canonical value
    text: str

    def __call__(self, env: str, name: str, value, n=None):
        return self.fn(env, name, value, n)


def _bounds_text(lo, hi, lo_open, hi_open) -> str:
    if lo is None and hi is None:
        return "finite"
    if hi is None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _inside(v, lo, hi, lo_open, hi_open) -> bool:
    if lo is not None and not (v > lo if lo_open else v >= lo):
        return False
    return hi is None or (v < hi if hi_open else v <= hi)


def real(lo=None, hi=None, *, lo_open=False, hi_open=False, what: str | None = None) -> Check:
    """A finite real number in the given bounds -> float.

    Args:
        lo: the lower bound (None: none).
        hi: the upper bound (None: none).
        lo_open: whether ``lo`` itself is excluded.
        hi_open: whether ``hi`` itself is excluded.
        what: the phrase of the error message (default: from the bounds).

    Returns:
        The check (its text the bounds, e.g. ``">= 0"``).
    """
    text = _bounds_text(lo, hi, lo_open, hi_open)
    if what is None:
        what = "a finite number" if text == "finite" else f"a number {text}"

    def fn(env, name, v, n=None):
        if not (is_real(v) and _inside(v, lo, hi, lo_open, hi_open)):
            raise ValueError(f"{env}: {name} must be {what}, got {v!r}")
        return float(v)

    return Check(fn, text)


def positive(hi=None) -> Check:
    """A finite number > 0 (and <= ``hi``) -> float.

    Args:
        hi: the upper bound (None: none).

    Returns:
        The check.
    """
    return real(
        0.0, hi, lo_open=True, what="a positive number" + ("" if hi is None else f" <= {hi:g}")
    )


def nonneg(hi=None) -> Check:
    """A finite number >= 0 (and <= ``hi``) -> float.

    Args:
        hi: the upper bound (None: none).

    Returns:
        The check.
    """
    return real(0.0, hi, what="a number >= 0" + ("" if hi is None else f" and <= {hi:g}"))


def integer(lo: int, hi: int) -> Check:
    """An integer in [lo, hi] -> int.

    Args:
        lo: the smallest value.
        hi: the largest value.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        if not (is_int(v) and lo <= v <= hi):
            raise ValueError(f"{env}: {name} must be an int in [{lo}, {hi}], got {v!r}")
        return int(v)

    return Check(fn, f"int in [{lo}, {hi}]")


def choice(*values) -> Check:
    """One of ``values`` (compared by equality, type-strict for strings).

    Args:
        *values: the allowed values.

    Returns:
        The check (its text the values, ``" | "``-separated).
    """

    def fn(env, name, v, n=None):
        if not any(type(v) is type(c) and v == c for c in values):
            raise ValueError(f"{env}: {name} must be one of {list(values)}, got {v!r}")
        return v

    return Check(fn, " | ".join(repr(c) for c in values))


def boolean() -> Check:
    def fn(env, name, v, n=None):
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{env}: {name} must be True or False, got {v!r}")
        return bool(v)

    return Check(fn, "True | False")


def optional(check: Check) -> Check:
    """``None`` or a value passing ``check``.

    Args:
        check: the check of a value that is not None.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        return None if v is None else check.fn(env, name, v, n)

    return Check(fn, f"None | {check.text}")


def slice_table(what: str, hi: float = math.inf) -> Check:
    """A mapping ``{observation slice name: value}``, each value a number
    in [0, hi] or a sequence of them (one per entry of the slice) -> dict of
    floats or tuples. The slice names and lengths are checked against the
    env's ``obs_slices`` once the env is built
    (:meth:`ctrlgym.envs.base.MujocoControlEnv._noise_vector`).

    Args:
        what: what each value is (in the messages, e.g. "standard deviation").
        hi: the largest value allowed.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        if not isinstance(v, dict) or not v:
            raise ValueError(
                f"{env}: {name} must be a non-empty dict {{slice name: {what}}}, got {v!r}"
            )
        out = {}
        for key, x in v.items():
            vals = x if isinstance(x, (list, tuple, np.ndarray)) else (x,)
            if not isinstance(key, str) or not all(is_real(y) and 0 <= y <= hi for y in vals):
                raise ValueError(
                    f"{env}: {name}[{key!r}] must be a {what} (a number in [0, {hi:g}] or one "
                    f"per entry of the slice), got {x!r}"
                )
            out[key] = float(x) if vals is not x else tuple(float(y) for y in vals)
        return out

    return Check(fn, f"{{slice: {what} in [0, {hi:g}]}}")


def _scale_entries(v) -> tuple | None:
    """One scale factor or a sequence of them as a tuple of floats (None if
    any entry is not a finite number > 0)."""
    vals = tuple(v) if isinstance(v, (list, tuple, np.ndarray)) else (v,)
    if not vals or not all(is_real(x) and x > 0 for x in vals):
        return None
    return tuple(float(x) for x in vals)


def scale_table() -> Check:
    """``{plant parameter: scale}``, each scale a finite number > 0 or a
    sequence of them (one per entry, e.g. per link) -> dict of floats or
    tuples. The names and entry counts are checked against the env's plant
    parameters once the env has its nominal values
    (:mod:`ctrlgym.envs.plant`)."""

    def fn(env, name, v, n=None):
        if not isinstance(v, dict):
            raise ValueError(f"{env}: {name} must be a dict {{parameter: scale > 0}}, got {v!r}")
        out = {}
        for key, x in v.items():
            vals = _scale_entries(x)
            if not isinstance(key, str) or vals is None:
                raise ValueError(
                    f"{env}: {name}[{key!r}] must be a scale factor > 0 (or one per entry), "
                    f"got {x!r}"
                )
            out[key] = vals[0] if not isinstance(x, (list, tuple, np.ndarray)) else vals
        return out

    return Check(fn, "{parameter: scale > 0}")


def range_table() -> Check:
    """``{plant parameter: (low, high)}`` with 0 < low <= high, finite ->
    dict of float pairs (the ranges of per-episode scale factors)."""

    def fn(env, name, v, n=None):
        if not isinstance(v, dict):
            raise ValueError(
                f"{env}: {name} must be a dict {{parameter: (low, high)}} of scale ranges, "
                f"got {v!r}"
            )
        out = {}
        for key, x in v.items():
            vals = _scale_entries(x) if isinstance(x, (list, tuple, np.ndarray)) else None
            if not isinstance(key, str) or vals is None or len(vals) != 2 or vals[0] > vals[1]:
                raise ValueError(
                    f"{env}: {name}[{key!r}] must be a (low, high) range of scale factors "
                    f"with 0 < low <= high, got {x!r}"
                )
            out[key] = vals
        return out

    return Check(fn, "{parameter: (low, high)}")


def pair(lo_limit=-math.inf, hi_limit=math.inf, unit: str = "", min_low=None) -> Check:
    """A finite (low, high) pair with low <= high inside [lo_limit, hi_limit]
    (and low >= ``min_low``) -> tuple of two floats.

    Args:
        lo_limit: the smallest low allowed.
        hi_limit: the largest high allowed.
        unit: the unit named in the error message.
        min_low: a further lower bound of low (None: none).

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        vals = list(v) if isinstance(v, (list, tuple, np.ndarray)) else None
        if vals is None or len(vals) != 2 or not all(is_real(x) for x in vals):
            raise ValueError(
                f"{env}: {name} must be a (low, high) pair of finite numbers, got {v!r}"
            )
        lo, hi = (float(x) for x in vals)
        if not lo <= hi:
            raise ValueError(f"{env}: {name} must satisfy low <= high, got {v!r}")
        if not (lo_limit <= lo and hi <= hi_limit):
            raise ValueError(
                f"{env}: {name} must lie in [{lo_limit:g}, {hi_limit:g}] {unit}, got {v!r}"
            )
        if min_low is not None and lo < min_low:
            raise ValueError(f"{env}: {name} must satisfy low >= {min_low:g}, got {v!r}")
        return lo, hi

    inside = (
        "" if (lo_limit, hi_limit) == (-math.inf, math.inf) else f" in [{lo_limit:g}, {hi_limit:g}]"
    )
    return Check(fn, f"(low, high), low <= high{inside}")


def nonneg_tuple(names: tuple[str, ...], unit: str = "", hi=math.inf) -> Check:
    """One finite number in [0, ``hi``] per entry of ``names`` (e.g.
    ``("force_std", "torque_std")``; ``hi`` one bound or one per entry),
    Python or numpy scalars, never booleans -> tuple of floats.

    Args:
        names: the entries' names (in the messages).
        unit: the unit named in the error message.
        hi: the upper bound, one for all or a tuple of one per entry.

    Returns:
        The check.
    """
    n = len(names)
    his = tuple(hi) if isinstance(hi, tuple) else (hi,) * n
    shape = "(" + ", ".join(names) + ")"
    if all(h == math.inf for h in his):
        bound = ">= 0"
    elif len(set(his)) == 1:
        bound = f">= 0 and <= {his[0]:g}"
    else:
        bound = ">= 0 and <= (" + ", ".join(f"{h:g}" for h in his) + ")"
    what = f"a {shape} {'pair' if n == 2 else 'tuple'} of finite numbers {bound}" + (
        f" [{unit}]" if unit else ""
    )

    def fn(env, name, v, n_=None):
        if not (
            (isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim == 1))
            and len(v) == n
            and all(is_real(x) and 0 <= x <= h for x, h in zip(v, his))
        ):
            raise ValueError(f"{env}: {name} must be {what}, got {v!r}")
        return tuple(float(x) for x in v)

    return Check(fn, f"{shape}, each {bound}")


def per_item(item: str, lo=None, hi=None, *, allow_zero: bool = False) -> Check:
    """A scalar or one value per ``item`` (the count comes from the option
    ``n_links`` resolved before it), each > 0 (>= 0 with ``allow_zero``) and
    inside [lo, hi] -> tuple of floats. Resolved by :func:`resolve` with the
    count; alone it returns the raw value checked entry by entry.

    Args:
        item: what an entry is per (in the messages, e.g. "joint").
        lo: the smallest value allowed (with ``hi``; None: none).
        hi: the largest value allowed (with ``lo``; None: none).
        allow_zero: whether 0 is allowed.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        if isinstance(v, (numbers.Real, np.bool_)):  # a scalar for every item (bools fail below)
            vals = (v,) * (n or 1)
        else:
            try:
                vals = tuple(v)
            except TypeError:
                vals = (v,)
        if n is not None and len(vals) != n:
            raise ValueError(f"{env}: {name} needs {n} values (one per {item}), got {v!r}")
        for x in vals:
            if not is_real(x) or x < 0 or (x == 0 and not allow_zero):
                raise ValueError(
                    f"{env}: {name} must be {'>= 0' if allow_zero else 'positive'} "
                    f"numbers, got {v!r}"
                )
        if lo is not None or hi is not None:
            for x in vals:
                if not (lo is None or x >= lo) or not (hi is None or x <= hi):
                    raise ValueError(f"{env}: {name} must be in [{lo:g}, {hi:g}], got {v!r}")
        return tuple(float(x) for x in vals)

    rng = ("> 0" if not allow_zero else ">= 0") if lo is None else f"[{lo:g}, {hi:g}]"
    return Check(fn, f"scalar or one per {item}, each {rng}")


def pair_per_item(item: str, unit: str, limit: float) -> Check:
    """One (low, high) pair for every ``item`` or one pair per item (the count
    from the option resolved before, as :func:`per_item`), each finite,
    low < high, inside [-limit, limit] -> tuple of (low, high) float pairs.

    Args:
        item: what a pair is per (in the messages, e.g. "joint").
        unit: the unit named in the error message.
        limit: the largest ``|low|``, ``|high|`` allowed.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        def one(p):
            vals = list(p) if isinstance(p, (list, tuple, np.ndarray)) else None
            if vals is None or len(vals) != 2 or not all(is_real(x) for x in vals):
                raise ValueError(
                    f"{env}: {name} must be a (low, high) pair [{unit}] or one pair per {item}, "
                    f"got {v!r}"
                )
            lo, hi = (float(x) for x in vals)
            if not lo < hi:
                raise ValueError(f"{env}: {name} needs low < high, got {p!r} in {v!r}")
            if not (-limit <= lo and hi <= limit):
                raise ValueError(
                    f"{env}: {name} must lie in [{-limit:g}, {limit:g}] {unit}, got {p!r}"
                )
            return lo, hi

        seq = isinstance(v, (list, tuple, np.ndarray)) and len(v) > 0
        if seq and all(isinstance(p, (list, tuple, np.ndarray)) for p in v):
            pairs = tuple(one(p) for p in v)
            if n is not None and len(pairs) != n:
                raise ValueError(
                    f"{env}: {name} needs one (low, high) pair or {n} pairs (one per {item}), "
                    f"got {len(pairs)}: {v!r}"
                )
            return pairs
        return (one(v),) * (n or 1)

    return Check(fn, f"(low, high) or one pair per {item}, low < high, in [{-limit:g}, {limit:g}]")


def vector(n_from: str | int, what: str, limit: float = math.inf) -> Check:
    """``n`` finite numbers (``n`` an int, or the name of an int option
    resolved before), each a real number (no bools, no strings) with
    ``|x| <= limit`` -> float array.

    Args:
        n_from: the number of entries (the count the option is resolved with),
            or the name of the int option giving it (for the check's text).
        what: what the entries are (in the messages, e.g. "angles [rad]").
        limit: the largest ``|x|`` allowed.

    Returns:
        The check.
    """

    def fn(env, name, v, n=None):
        vals = list(v) if isinstance(v, (list, tuple, np.ndarray)) else None
        bad = vals is None or len(vals) != n or not all(is_real(x) for x in vals)
        if bad:
            raise ValueError(f"{env}: {name} must be {n} finite {what}, got {v!r}")
        a = np.asarray(vals, dtype=float)
        if not np.all(np.abs(a) <= limit):
            raise ValueError(
                f"{env}: {name} must be {n} finite {what} with |x| <= {limit:g}, got {v!r}"
            )
        return a

    bound = "" if limit == math.inf else f", each |x| <= {limit:g}"
    return Check(fn, f"{n_from if isinstance(n_from, int) else n_from} finite {what}{bound}")


# --- the declaration ------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Option:
    """One keyword of an env: ``name``, ``default``, ``unit``, ``check`` (its
    range), ``doc``. ``count`` names an earlier int option that sizes a
    per-item or vector value (e.g. ``"n_links"``)."""

    name: str
    default: object
    unit: str
    check: Check
    doc: str
    count: str | int | None = None

    def parse(self, env: str, value, resolved: dict):
        """The value checked and in canonical form (:attr:`check`, with the count
        of :attr:`count` resolved).

        Args:
            env: the env id the error message starts with.
            value: the value given.
            resolved: the options resolved before this one (where a ``count``
                option's value is read).

        Returns:
            The canonical value.

        Raises:
            ValueError: naming the env, the option and the value, if it fails the
                check.
        """
        n = (
            self.count
            if self.count is None or isinstance(self.count, int)
            else resolved[self.count]
        )
        return self.check(env, self.name, value, n)


def merge(*groups) -> tuple[Option, ...]:
    """Options of several groups; a later group's option replaces an earlier
    one of the same name in place (e.g. an env's own default for
    ``episode_seconds``).

    Args:
        *groups: sequences of options, in order.

    Returns:
        The merged options, in first-appearance order.
    """
    out: dict[str, Option] = {}
    for group in groups:
        for opt in group:
            out[opt.name] = opt
    return tuple(out.values())


def precision_options(unit: str, error: str, near: str) -> tuple[Option, Option]:
    """``w_precision`` (default 0: no term) and ``precision_scale`` s [unit]
    (default 0.05, inside :data:`PRECISION_SCALE_RANGE`) of a training-time
    reward term w exp(-||e||^2 / s^2) (:func:`precision`).

    Args:
        unit: the error's unit (``"rad"``, ``"m"``).
        error: the error's norm as the docs write it (``"||e_x||"``).
        near: what the term rewards being near (``"target"``, ``"reference"``).

    Returns:
        The two options.
    """
    return (
        Option(
            "w_precision",
            0.0,
            "-",
            nonneg(MAX_WEIGHT),
            f"weight of the precision term exp(-{error}^2 / s^2), a reward near the "
            f"{near} (0: no term)",
        ),
        Option(
            "precision_scale",
            0.05,
            unit,
            real(*PRECISION_SCALE_RANGE),
            "s, the precision term's width",
        ),
    )


def precision(cfg) -> tuple[float, float] | None:
    """``(w_precision, precision_scale)`` of resolved options ``cfg``
    (:func:`precision_options`), or None when the weight is 0 (no term).

    Args:
        cfg: the resolved options (a mapping).

    Returns:
        ``(w, s)`` or None.
    """
    return (cfg["w_precision"], cfg["precision_scale"]) if cfg["w_precision"] > 0 else None


def link_options(length: float, count: str = "n_links") -> tuple[Option, Option]:
    """``link_lengths`` [m] and ``link_masses`` [kg] of a planar arm of
    uniform rods (default length ``length``, mass 1 kg), sized by the int
    option ``count``, inside :data:`LINK_LENGTH_RANGE` / :data:`LINK_MASS_RANGE`.

    Args:
        length: the default link length [m].
        count: the name of the int option that sizes them.

    Returns:
        The two options.
    """
    return (
        Option(
            "link_lengths",
            length,
            "m",
            per_item("link", *LINK_LENGTH_RANGE),
            "link lengths (uniform rods)",
            count=count,
        ),
        Option(
            "link_masses", 1.0, "kg", per_item("link", *LINK_MASS_RANGE), "link masses", count=count
        ),
    )


class UnknownOption(ValueError, TypeError):
    """A keyword the env does not have (a ``TypeError`` too, as Python's own
    error for an unexpected keyword argument)."""


def resolve(env: str, declared: tuple[Option, ...], kwargs: dict) -> dict:
    """Validate ``kwargs`` against ``declared``.

    Args:
        env: the env id the error messages start with.
        declared: the env's options, in declaration order.
        kwargs: the keywords given.

    Returns:
        Every option's value in canonical form (defaults filled in, in
            declaration order).

    Raises:
        UnknownOption: naming keywords the env does not have.
        ValueError: naming the keyword and the value that fails its check.
    """
    names = {o.name for o in declared}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise UnknownOption(f"{env}: unknown keyword(s) {unknown}; known: {sorted(names)}")
    out: dict = {}
    for opt in declared:
        value = kwargs.get(opt.name, opt.default)
        if value is None and opt.default is None:
            out[opt.name] = None
            continue
        out[opt.name] = opt.parse(env, value, out)
    return out


def signature(declared: tuple[Option, ...]) -> inspect.Signature:
    """The keyword-only signature ``(*, name=default, ...)``.

    Args:
        declared: the options.

    Returns:
        The signature.
    """
    return inspect.Signature(
        [
            inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY, default=o.default)
            for o in declared
        ]
    )


def _fmt_default(v) -> str:
    return repr(v)


def docstring_table(declared: tuple[Option, ...]) -> str:
    """The options as an indented reST list for the class docstring.

    Args:
        declared: the options.

    Returns:
        The list, one line per option, after an introductory line.
    """
    lines = [
        "Keyword options (``gym.make(id, **options)``; every one also in "
        "``env.unwrapped.config``):",
        "",
    ]
    for o in declared:
        unit = f" [{o.unit}]" if o.unit else ""
        lines.append(
            f"- ``{o.name}`` = ``{_fmt_default(o.default)}``{unit}, {o.check.text}: {o.doc}"
        )
    return "\n".join(lines)


def table_cell(text: str) -> str:
    """``text`` for a Markdown table cell: its ``|`` escaped, so that a norm
    such as ``||e_x||`` does not split the cell.

    Args:
        text: the cell's text.

    Returns:
        The escaped text.
    """
    return text.replace("|", "\\|")


def markdown_table(declared: tuple[Option, ...]) -> str:
    """The documentation's table (docs/envs.md) of the options: keyword,
    default, unit, range, meaning.

    Args:
        declared: the options.

    Returns:
        The Markdown table.
    """
    rows = ["| keyword | default | unit | range | meaning |", "|---|---|---|---|---|"]
    for o in declared:
        # "a | b" reads "a or b" in a table cell; an absolute value |x| stays, escaped
        text = o.check.text.replace("|x|", "\0").replace("|", "or").replace("\0", "\\|x\\|")
        rows.append(
            f"| `{o.name}` | `{_fmt_default(o.default)}` | {o.unit or '-'} | {text} | "
            f"{table_cell(o.doc)} |"
        )
    return "\n".join(rows)
