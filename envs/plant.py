"""Plants that differ from the nominal model: the ``plant`` and ``randomize`` keywords.

Every env names the physical parameters that can be scaled
(``MujocoControlEnv.PLANT``, e.g. the quadrotor's ``mass`` or the FJR's
``K``) and their nominal values, which its other keywords set
(``env.plant_nominal``). Two keywords scale them, as factors of the nominal
values:

- ``plant={name: s}`` fixes the plant for the env's life; ``s`` is one
  factor or one per entry (per link, per axis);
- ``randomize={name: (lo, hi)}`` draws a factor per entry and per episode,
  uniformly in [lo, hi], at every ``reset``, on top of ``plant`` (one
  factor for all entries of the parameters an env lists in
  ``PLANT_SHARED``, e.g. the quadrotor's inertia, so that a draw is always
  a rigid body's).

The env builds the plant's MJCF from the scaled values with the same
builder as the nominal one (so a scaled link length moves its child bodies,
its centre of mass and its inertia together) and simulates that; the
nominal MJCF stays ``env.mjcf``, which is what every model-based reference
policy compiles: the policies keep the nominal model. A randomised plant is
written into the env's compiled ``MjModel`` in place (:func:`copy_parameters`),
so ``env.model`` and every ``MjData`` of it stay valid.

The draws come from a child of the env's generator (``np_random.spawn``):
the same seed gives the same plants, and the start states of a randomised
env are those of the nominal env with the same seed. A plant that the
simulation cannot resolve is refused with a ``ValueError`` that names the
keyword and the values, never redrawn, before MuJoCo's compiler sees it:

- every parameter has a physical range (:class:`Parameter`), and each
  value a scale factor produces is checked against it (the ``randomize``
  box at both ends of each factor: a value is linear in its factor);
- the checks that couple parameters (the FJR's stiffness against
  ``sim_dt``, the arm's reach) are each monotone in every factor they
  depend on (:class:`Constraint`), so the construction checks each one at
  its worst corner of the box, which proves every draw valid; a factor in
  which a check is not monotone cannot be randomised (the range is refused).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

#: float fields of MjModel that a plant may change: the float64 arrays of a
#: compiled model (the plant's topology is the nominal one; only values
#: differ). Filled on first use (:func:`copy_parameters`).
_FLOAT_FIELDS: list[str] = []


class Parameter(NamedTuple):
    """A physical parameter that ``plant``/``randomize`` scale: its unit,
    what it is, and the range [low, high] (in ``unit``) that every simulated
    value must lie in (the range of the keyword that sets it, where there is
    one)."""

    unit: str
    what: str
    low: float
    high: float


class Constraint(NamedTuple):
    """A check of :meth:`MujocoControlEnv._check_plant` that couples
    parameters, with the direction in which it gets worse in each factor it
    depends on: +1 as the factor grows, -1 as it shrinks, 0 not monotone (the
    factor cannot be randomised). The worst corner of a ``randomize`` box
    is then the one that takes every factor to its worse end."""

    what: str
    worse: dict


def _fmt(v) -> str:
    v = np.asarray(v, dtype=float)
    return repr(float(v)) if v.ndim == 0 else repr(v.tolist())


def check_ranges(env_id: str, params: dict, values: dict, source: dict) -> None:
    """Every entry of ``values`` inside its :class:`Parameter`'s range.

    Args:
        env_id: the env id the error message starts with.
        params: the env's ``PLANT`` (name -> :class:`Parameter`).
        values: the plant's values (name -> float or array, in the units of
            ``PLANT``).
        source: name -> the keyword text that set it (e.g.
            ``"plant['mass']=1e+300"``); the names it lacks are not checked.

    Raises:
        ValueError: naming the keyword text ``source[name]``, the value it
            gives and the range.
    """
    for name, v in values.items():
        if name not in source:
            continue
        p = params[name]
        arr = np.asarray(v, dtype=float)
        if not (np.all(np.isfinite(arr)) and np.all(arr >= p.low) and np.all(arr <= p.high)):
            raise ValueError(
                f"{env_id}: {source[name]} gives {name}={_fmt(v)} {p.unit}, outside its range "
                f"[{p.low!r}, {p.high!r}] {p.unit} ({p.what})"
            )


def worst_corners(env_id: str, ranges: dict, nominal: dict, constraints) -> list[dict]:
    """The corners of the ``randomize`` box to check: every factor at its
    low end, every factor at its high end (the compiler's and the ranges'
    extremes), and each :class:`Constraint`'s worst corner.

    Args:
        env_id: the env id the error message starts with.
        ranges: the resolved ``randomize`` table (name -> (low, high)).
        nominal: the nominal values (for the number of entries).
        constraints: the env's :class:`Constraint` s.

    Returns:
        The distinct corners, each name -> factors (one per entry).

    Raises:
        ValueError: for a factor in which a constraint is not monotone
            (direction 0), unless its range is a single value.
    """

    def corner(pick) -> dict:
        return {n: np.full(np.size(nominal[n]), r[pick(n)]) for n, r in ranges.items()}

    out = [corner(lambda n: 0), corner(lambda n: 1)]
    for c in constraints:
        for name in ranges:
            if c.worse.get(name) == 0 and ranges[name][0] != ranges[name][1]:
                raise ValueError(
                    f"{env_id}: randomize[{name!r}]={ranges[name]!r} cannot be proven "
                    f"valid for every draw: the check '{c.what}' is not monotone in {name}, so "
                    "no corner of the range bounds it; fix the value with plant= (checked "
                    "exactly) or narrow the range to one value"
                )
        if any(c.worse.get(n, 0) for n in ranges):
            out.append(corner(lambda n, c=c: 1 if c.worse.get(n, -1) > 0 else 0))
    unique = {}
    for k in out:
        unique.setdefault(tuple((n, float(v[0])) for n, v in k.items()), k)
    return list(unique.values())


def resolve(env_id: str, what: str, table: dict | None, nominal: dict) -> dict:
    """``{name: scale factors}`` of the checked ``table`` of the keyword
    ``what``. Ranges (the ``randomize`` table) keep their (low, high) pair
    per parameter.

    Args:
        env_id: the env id the error messages start with.
        what: the keyword, ``"plant"``, ``"randomize"`` (or another scale
            table, e.g. ``"controller_model"``).
        table: the keyword's checked value (None: empty).
        nominal: the nominal values (name -> float or array).

    Returns:
        name -> float arrays shaped like the nominal values (read-only), or
            (low, high) pairs for ``"randomize"``.

    Raises:
        ValueError: naming an unknown parameter or a wrong number of entries.
    """
    out = {}
    for name, value in (table or {}).items():
        if name not in nominal:
            raise ValueError(
                f"{env_id}: {what} names the plant parameter {name!r}, which this env does not "
                f"have; its plant parameters: {sorted(nominal)}"
            )
        size = np.size(nominal[name])
        if what == "randomize":
            out[name] = (float(value[0]), float(value[1]))
            continue
        scale = np.asarray(value, dtype=float)
        if scale.size not in (1, size):
            raise ValueError(
                f"{env_id}: {what}[{name!r}] needs one scale factor or {size} (one per entry), "
                f"got {len(value)}"
            )
        out[name] = np.broadcast_to(scale.reshape(-1) if scale.size > 1 else scale, (size,))
    return out


def scaled(nominal: dict, *scale_sets: dict) -> dict:
    """The plant's values: every nominal value times its factors in each of
    ``scale_sets`` (a missing name: factor 1); float arrays, or floats where
    the nominal value is a float.

    Args:
        nominal: the nominal values (name -> float or array).
        *scale_sets: scale tables (name -> factors) of :func:`resolve` or
            :func:`draw`, applied in order.

    Returns:
        name -> the scaled value.
    """
    out = {}
    for name, value in nominal.items():
        v = np.array(value, dtype=float).reshape(-1)
        for scales in scale_sets:
            if name in scales:
                with np.errstate(over="ignore"):  # inf: refused by check_ranges
                    v = v * scales[name]
        out[name] = float(v[0]) if np.ndim(value) == 0 else v
    return out


def draw(rng: np.random.Generator, ranges: dict, nominal: dict, shared=()) -> dict:
    """Factors uniform in each parameter's (low, high), in the order of
    ``ranges``: one per entry, or one for all entries of a parameter in
    ``shared`` (e.g. the quadrotor's inertia, scaled as a whole so that it
    stays a rigid body's).

    Args:
        rng: the numpy ``Generator`` to draw from.
        ranges: name -> (low, high).
        nominal: the nominal values (for the number of entries).
        shared: the names drawn with one factor for all entries.

    Returns:
        name -> the factors, one per entry.
    """
    out = {}
    for name, (lo, hi) in ranges.items():
        size = np.size(nominal[name])
        out[name] = (
            np.full(size, rng.uniform(lo, hi)) if name in shared else rng.uniform(lo, hi, size)
        )
    return out


def copy_parameters(dst: mujoco.MjModel, src: mujoco.MjModel) -> None:
    """Write every float64 array of ``src`` into ``dst`` in place (two
    compiled models of the same topology: masses, inertias, positions,
    stiffnesses, gears and the quantities MuJoCo derives from them, such as
    ``body_subtreemass`` and ``dof_invweight0``).

    Args:
        dst: the model written in place (e.g. ``env.model``).
        src: the model of the new plant.

    Raises:
        RuntimeError: if a field's shape differs (another structure).
    """
    if not _FLOAT_FIELDS:
        for name in dir(src):
            if name.startswith("_"):
                continue
            try:
                v = getattr(src, name)
            except Exception:  # noqa: BLE001 - properties MuJoCo refuses to read here
                continue
            if isinstance(v, np.ndarray) and v.dtype == np.float64:
                _FLOAT_FIELDS.append(name)
    for name in _FLOAT_FIELDS:
        d, s = getattr(dst, name), getattr(src, name)
        if d.shape != s.shape:
            raise RuntimeError(
                f"ctrlgym: the plant's model has another structure ({name}: {s.shape} vs "
                f"{d.shape}); only parameter values may differ"
            )
        d[...] = s


def info_items(values: dict) -> dict:
    """The plant's values as ``info`` entries ``plant_<name>`` (copies).

    Args:
        values: the plant's values (name -> float or array).

    Returns:
        ``{"plant_<name>": value}``.
    """
    return {f"plant_{k}": (np.array(v) if np.ndim(v) else float(v)) for k, v in values.items()}


def markdown_table(params: dict) -> str:
    """The documentation's table (docs/envs.md) of an env's plant parameters: name, unit, the
    range of the simulated value, what it is.

    Args:
        params: name -> :class:`Parameter` (an env's ``PLANT``).

    Returns:
        The Markdown table.
    """
    rows = ["| parameter | unit | range | what |", "|---|---|---|---|"]
    for name, p in params.items():
        rows.append(f"| `{name}` | {p.unit} | [{p.low:g}, {p.high:g}] | {p.what} |")
    return "\n".join(rows)
