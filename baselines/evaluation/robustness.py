"""Robustness curves: ``python train.py robustness``.

Each ``--vary PARAM=LO:HI:N`` is a one-dimensional sweep of one env keyword
over N evenly spaced values from LO to HI, the other keywords at their
given (or default) values. At every grid point every policy (analytic
controllers, ``zero``, ``sb3:RUN_DIR`` agents, residual agents) runs the
same seeded episodes through :func:`.evaluate.evaluate` (the code of
``train.py eval``; the initial states are checked equal across policies at
each point), and each metric gets its mean with a 95 % percentile bootstrap
interval over the episodes (:func:`.parallel.episode_interval`).

A *group* (``--group NAME SPEC [SPEC ...]``, e.g. the five training seeds of
one recipe) is drawn as one curve: at each point the interquartile mean
(IQM) of every member's episodes pooled, with a 95 % stratified bootstrap
interval (the members resampled, then each one's episodes; Agarwal et al.,
"Deep RL at the edge of the statistical precipice", NeurIPS 2021:
:func:`group_interval`). A 0/1 outcome (``success``, a flag such as
``diverged``) gets the pooled mean instead, the group's rate: the IQM of
0/1 scores is (rate - 25 %) / 50 % clipped to [0, 1], 100 % once three
episodes in four succeed. A metric is such an outcome when every episode of
every policy at every point scored it 0 or 1 (``result["group_rates"]``;
:func:`regroup`). Its members run on the
same seeded episodes as every other policy.

PARAM names an env keyword, or one entry of it:

- ``NAME``: a scalar keyword (``gust``, ``motor_tau``, ``action_delay``;
  integer keywords take integral grid values only);
- ``NAME.KEY``: an entry of a dict keyword, e.g. ``obs_noise.omega`` (the
  standard deviation of the noise on the ``omega`` slice);
- ``NAME[I]``: entry I of a vector keyword, e.g. ``wind[0]`` (the wind
  force along x; the other entries keep their value, zero for ``None``);
- ``NAME.KEY[I]``: entry I of a dict keyword's per-entry value, e.g.
  ``plant.link_masses[0]`` (the first link's mass factor; the other links
  keep theirs, 1 for a scale factor not given, 0 for a noise level).

Model error: ``plant.KEY`` (e.g. ``plant.K``, ``plant.mass``) scales the
simulated plant only, and the analytic controllers keep the nominal model
of the keywords (docs/theory.md §5); ``controller_model.KEY`` scales the
arm's built-in controller's model. A plain keyword that describes the plant
(``link_masses``, ``K``, ``B``) is compiled into the MJCF that the analytic
controllers read their model from, so varying it moves the controllers'
model with the plant: a change of plant, not a model error.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from ...envs.registration import env_class
from .evaluate import check_duplicates, check_episodes, check_specs, make_policy, metrics_for
from .parallel import CONFIDENCE, episode_interval, evaluate_all

#: bootstrap resamples per interval
REPS = 2000
_PARAM = re.compile(r"^([A-Za-z_]\w*)(?:\.(\w+))?(?:\[(\d+)\])?$")
#: dict keywords whose values are scale factors (1: unchanged)
_SCALE_TABLES = ("plant", "controller_model")


#: the most grid points of one ``--vary``
MAX_POINTS = 1000


class RobustnessError(ValueError):
    """A bad ``--vary`` or argument, named."""


def parse_vary(text: str) -> tuple[str, list[float]]:
    """``"PARAM=LO:HI:N"`` -> (PARAM, the N values from LO to HI).

    Args:
        text: the ``--vary`` text.

    Returns:
        ``(PARAM, values)``: the N evenly spaced values, LO and HI included.

    Raises:
        RobustnessError: for a malformed text, LO >= HI, a non-finite bound,
            N < 2 or N > :data:`MAX_POINTS`.
    """
    param, eq, grid = str(text).partition("=")
    parts = grid.split(":")
    if not eq or not _PARAM.match(param) or len(parts) != 3:
        raise RobustnessError(
            f"--vary must look like PARAM=LO:HI:N (e.g. gust=0:2:5, obs_noise.omega=0:0.1:5, "
            f"wind[0]=0:4:5), got {text!r}"
        )
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise RobustnessError(f"--vary {text!r}: LO and HI must be numbers, N an integer") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or n < 2 or hi <= lo:
        raise RobustnessError(f"--vary {text!r}: needs finite LO < HI and N >= 2")
    if n > MAX_POINTS:
        raise RobustnessError(f"--vary {text!r}: N must be at most {MAX_POINTS}, got {n}")
    return param, np.linspace(lo, hi, n).tolist()


def _option(env_id: str, name: str):
    for opt in env_class(env_id).options():
        if opt.name == name:
            return opt
    known = [o.name for o in env_class(env_id).options()]
    raise RobustnessError(f"--vary: {env_id} has no keyword {name!r}; known: {known}")


def apply(env_id: str, env_kwargs: dict, param: str, value: float) -> dict:
    """``env_kwargs`` with PARAM set to ``value`` (see the module docstring);
    the env checks the value when it is built.

    Args:
        env_id: the registered env id.
        env_kwargs: the env keywords (not modified).
        param: ``NAME``, ``NAME.KEY``, ``NAME[I]`` or ``NAME.KEY[I]``.
        value: the value (in the keyword's unit, or a scale factor).

    Returns:
        A new keyword dict.

    Raises:
        RobustnessError: for an unknown keyword, a keyword of the wrong kind
            (not a dict, vector or number), an entry it does not have, or a
            fractional value of an integer keyword.
    """
    name, key, index = _PARAM.match(param).groups()
    opt = _option(env_id, name)
    kw = dict(env_kwargs)
    current = kw.get(name, opt.default)
    if key is not None:
        if isinstance(current, str) and name in _SCALE_TABLES:
            current = None  # e.g. controller_model="exact": no scale given yet
        if current is not None and not isinstance(current, dict):
            raise RobustnessError(f"--vary {param}: {name} is not a dict keyword")
        table = dict(current or {})
        if index is None:
            table[key] = float(value)
        else:
            table[key] = _with_entry(
                env_id, kw, param, name, key, table.get(key), int(index), value
            )
        kw[name] = table
    elif index is not None:
        size = opt.count if isinstance(opt.count, int) else None
        base = np.zeros(size or int(index) + 1) if current is None else np.array(current, float)
        if base.ndim != 1 or int(index) >= base.size:
            raise RobustnessError(
                f"--vary {param}: {name} has no entry {index} (its value: {current!r})"
            )
        base[int(index)] = value
        kw[name] = tuple(base.tolist())
    elif isinstance(opt.default, bool) or not isinstance(opt.default, int | float | type(None)):
        raise RobustnessError(f"--vary {param}: {name} is not a numeric keyword")
    elif isinstance(opt.default, int):
        if value != round(value):
            raise RobustnessError(
                f"--vary {param}: {name} takes integers; the grid gives {value!r} "
                "(choose LO, HI and N so that every value is whole)"
            )
        kw[name] = int(round(value))
    else:
        kw[name] = float(value)
    return kw


def _with_entry(env_id, env_kwargs, param, name, key, current, index, value) -> tuple:
    """The per-entry value of ``name[key]`` with entry ``index`` set to
    ``value``: the size is the env's (its plant parameter's entries, or the
    observation slice's), the other entries keep ``current`` (a number or
    one per entry) or, without it, 1 for a scale factor and 0 otherwise."""
    env = env_class(env_id)(**{k: v for k, v in env_kwargs.items() if k != name})
    try:
        if name in _SCALE_TABLES:
            if key not in env.plant_nominal:
                raise RobustnessError(
                    f"--vary {param}: {env_id} has no plant parameter {key!r}; "
                    f"its plant parameters: {sorted(env.plant_nominal)}"
                )
            size, fill = int(np.size(env.plant_nominal[key])), 1.0
        else:
            slices = dict(getattr(env, "obs_slices", None) or {})
            if key not in slices:
                raise RobustnessError(f"--vary {param}: {env_id} has no observation slice {key!r}")
            size, fill = len(range(*slices[key].indices(env.observation_space.shape[0]))), 0.0
    finally:
        env.close()
    base = np.full(size, fill) if current is None else np.broadcast_to(current, size).astype(float)
    if index >= size:
        raise RobustnessError(
            f"--vary {param}: {name}[{key!r}] has {size} entries, not {index + 1}"
        )
    base[index] = value
    return tuple(base.tolist())


def iqm(x) -> float:
    """The interquartile mean: the mean of the middle half of the sorted
    values (int(n / 4) cut from each end, as scipy's trim_mean(x, 0.25)).

    Args:
        x: the values (any shape, flattened).

    Returns:
        The IQM.
    """
    x = np.sort(np.asarray(x, dtype=float).ravel())
    k = int(0.25 * x.size)
    return float(x[k : x.size - k].mean())


def group_interval(runs, reps: int = REPS, seed: int = 0, trim: float = 0.25) -> list[float]:
    """[lo, IQM, hi] of the scores of several runs (rows: runs, columns:
    episodes): the IQM of all scores pooled, with the 95 % percentile
    interval of a stratified bootstrap (runs resampled with replacement,
    then the episodes within each resampled run). ``trim=0`` gives the
    pooled mean instead (e.g. of a success rate).

    Args:
        runs: the scores ``(runs, episodes)``.
        reps: the number of bootstrap resamples.
        seed: the resampling seed.
        trim: the fraction cut from each end of the sorted scores, in [0, 0.5)
            (0.25: the IQM; 0: the mean).

    Returns:
        ``[lo, estimate, hi]``.

    Raises:
        ValueError: if ``runs`` is not a non-empty 2-D array, or ``trim`` is
            outside [0, 0.5).
    """
    R = np.asarray(runs, dtype=float)
    if R.ndim != 2 or R.size == 0:
        raise ValueError(f"group_interval: runs must be (runs, episodes), got shape {R.shape}")
    if not 0 <= trim < 0.5:
        raise ValueError(f"group_interval: trim must be in [0, 0.5), got {trim!r}")
    k, e = R.shape
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, k, (reps, k))
    cols = rng.integers(0, e, (reps, k, e))
    samples = np.sort(R[rows[:, :, None], cols].reshape(reps, k * e), axis=1)
    cut = int(trim * k * e)
    boot = samples[:, cut : k * e - cut].mean(axis=1)
    pooled = np.sort(R.ravel())
    a = (1 - CONFIDENCE) / 2
    return [
        float(np.quantile(boot, a)),
        float(pooled[cut : k * e - cut].mean()),
        float(np.quantile(boot, 1 - a)),
    ]


def check_groups(groups: dict, policies) -> dict:
    """``{name: [spec, ...]}`` with names unlike the policies' and each other's.

    Args:
        groups: ``{name: [spec, ...]}``, or None.
        policies: the ``--policy`` specs.

    Returns:
        The groups, each member list a list.

    Raises:
        RobustnessError: for an empty name, a name that is also a policy, or
            a group without members.
    """
    out = {}
    for name, specs in (groups or {}).items():
        if not isinstance(name, str) or not name.strip():
            raise RobustnessError(f"--group needs a NAME, got {name!r}")
        if name in policies:
            raise RobustnessError(f"--group {name!r}: the name is also a --policy")
        specs = list(specs)
        if not specs:
            raise RobustnessError(f"--group {name!r} has no members")
        out[name] = specs
    return out


def robustness(
    env_id: str,
    policies: list[str],
    varies: list[tuple[str, list[float]]],
    episodes: int = 20,
    seed: int = 1000,
    env_kwargs: dict | None = None,
    gains: dict | None = None,
    jobs: int = 1,
    gym_packages=(),
    progress=None,
    groups: dict | None = None,
) -> dict:
    """Every policy at every grid point of every sweep (module docstring).
    Returns ``{"env_id", "env_kwargs", "episodes", "seed", "confidence",
    "metrics": {name: unit}, "sweeps": [{"param", "values", "points":
    [{"value", "env_kwargs", "policies": {spec: {metric: [lo, mean, hi]}},
    "episodes": {spec: [metrics per episode]}}]}]}``.

    Args:
        env_id: the registered env id.
        policies: the policy specs.
        varies: one ``(PARAM, values)`` per sweep (:func:`parse_vary`).
        episodes: the number of episodes per policy and point.
        seed: the first reset seed (episode i: ``seed + i``).
        env_kwargs: the other env keywords, or None.
        gains: policy name (or spec) -> its gains, or None.
        jobs: the evaluations run at once (processes).
        gym_packages: modules each process imports first.
        progress: called with a line per evaluation done, or None.
        groups: ``{name: [spec, ...]}`` drawn as one curve each (the IQM; a
            0/1 outcome's pooled rate), or None.

    Returns:
        The result above; also ``"policies"`` (the requested specs),
            ``"groups"``, ``"group_rates"`` (the metrics whose every episode
            scored 0 or 1: a group's estimate is their pooled mean), each
            sweep's ``"unit"`` and each point's ``"groups": {name: {metric:
            [lo, IQM or rate, hi]}}``.

    Raises:
        RobustnessError: for bad arguments, a bad grid point, or gains for no
            policy.
        RuntimeError: if the policies of a point did not start from the same
            states.
    """
    policies = list(policies)
    groups = check_groups(groups, policies)
    members = [m for specs in groups.values() for m in specs]
    if not policies and not members:
        raise RobustnessError("give at least one --policy or --group")
    requested = policies
    policies = policies + members  # every spec evaluated once
    check_specs(policies)
    check_duplicates(policies)
    check_episodes(episodes)
    if not varies:
        raise RobustnessError("give at least one --vary PARAM=LO:HI:N")
    env_kwargs = dict(env_kwargs or {})
    gains = dict(gains or {})
    names = [spec[5:] if spec.startswith("ctrl:") else spec for spec in policies]
    for key in gains:
        if key not in names and key not in policies:
            raise RobustnessError(
                f"--set {key}.*: {key!r} is not among the policies {list(policies)}"
            )
    import gymnasium as gym

    # every policy built once (with its gains) before any episode runs: a bad
    # spec or gain fails here, not after the policies before it were evaluated
    # each policy's gains, keyed by its name or its whole spec (ctrl:NAME)
    own_gains = [gains.get(name, gains.get(spec)) for spec, name in zip(policies, names)]
    env = gym.make(env_id, **env_kwargs)
    try:
        for spec, g in zip(policies, own_gains):
            make_policy(spec, env, g, seed)
    finally:
        env.close()

    work, where = [], []
    for s, (param, values) in enumerate(varies):
        for p, value in enumerate(values):
            kw = apply(env_id, env_kwargs, param, value)
            try:  # a bad point fails here, before any episode runs
                gym.make(env_id, **kw).close()
            except (ValueError, TypeError) as exc:
                raise RobustnessError(f"--vary {param}={value!r}: {exc}") from None
            for spec, g in zip(policies, own_gains):  # the gains checked above
                work.append((env_id, spec, episodes, seed, kw, g))
                where.append((s, p))
    results = evaluate_all(work, jobs, gym_packages, progress)
    probe = env_class(env_id)(**env_kwargs)
    metric_units = {k: v[0] for k, v in metrics_for(probe).items()}
    probe.close()
    sweeps = []
    for s, (param, values) in enumerate(varies):
        points = []
        for p, value in enumerate(values):
            rows = [(w, r) for w, r, at in zip(work, results, where) if at == (s, p)]
            hashes = {w[1]: r["initial_obs_sha256"] for w, r in rows}
            if len({tuple(h) for h in hashes.values()}) != 1:
                raise RuntimeError(
                    f"{param}={value}: the policies did not start from the same states"
                )
            points.append(
                {
                    "value": value,
                    "env_kwargs": rows[0][0][4],
                    "policies": {
                        w[1]: {
                            m: episode_interval([e[m] for e in r["episodes"]], REPS)
                            for m in metric_units
                        }
                        for w, r in rows
                    },
                    "episodes": {w[1]: r["episodes"] for w, r in rows},
                }
            )
        name, key, _ = _PARAM.match(param).groups()
        unit = _option(env_id, name).unit
        sweeps.append(
            {
                "param": param,
                "unit": "" if key is not None else unit,
                "values": values,
                "points": points,
            }
        )
    result = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "episodes": episodes,
        "seed": seed,
        "confidence": CONFIDENCE,
        "policies": list(requested),
        "groups": groups,
        "metrics": metric_units,
        "sweeps": sweeps,
    }
    return regroup(result)


def regroup(result: dict) -> dict:
    """Fill in ``result``'s group curves from its points' episodes: each
    point's ``"groups": {name: {metric: [lo, estimate, hi]}}`` and
    ``"group_rates"``. The estimate is the IQM of the members' episodes
    pooled, and for a 0/1 outcome (a metric that every episode of every
    policy scored 0 or 1: success, a flag) their pooled rate
    (:func:`group_interval`). :func:`robustness` ends with it; it also
    re-aggregates a ``robustness.json`` written before the rate rule.

    Args:
        result: a :func:`robustness` result (``"groups"``, ``"metrics"`` and
            each point's ``"episodes"`` are read).

    Returns:
        ``result``, updated in place.
    """
    metrics, groups = result["metrics"], result.get("groups") or {}
    points = [pt for sweep in result["sweeps"] for pt in sweep["points"]]
    episodes = [e for pt in points for eps in pt["episodes"].values() for e in eps]
    rates = {m for m in metrics if all(e[m] in (0.0, 1.0) for e in episodes)}
    for pt in points:
        pt["groups"] = {
            g: {
                m: group_interval(
                    [[e[m] for e in pt["episodes"][spec]] for spec in specs],
                    REPS,
                    trim=0.0 if m in rates else 0.25,
                )
                for m in metrics
            }
            for g, specs in groups.items()
        }
    result["group_rates"] = sorted(rates)
    return result


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit not in ("", "-") else name


def axis_labels(sweep: dict, metric: str, metric_unit: str) -> tuple[str, str]:
    """(x label: the varied keyword and its unit, y label: the metric and its unit).

    Args:
        sweep: a sweep of a :func:`robustness` result.
        metric: the metric's name.
        metric_unit: its unit.

    Returns:
        The two labels (``name [unit]``, or the name alone without a unit).
    """
    return _label(sweep["param"], sweep.get("unit", "")), _label(metric, metric_unit)


def write(result: dict, out: Path) -> list[str]:
    """``robustness.json`` and one PNG per (sweep, metric) in ``out``:
    each policy's mean with its 95 % band against the varied value.

    Args:
        result: a :func:`robustness` result.
        out: the output directory (created).

    Returns:
        The paths written (the JSON file first).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "robustness.json"
    path.write_text(json.dumps(result, indent=1))
    files = [str(path)]
    for sweep in result["sweeps"]:
        x = np.array(sweep["values"])
        for metric, unit in result["metrics"].items():
            fig, ax = plt.subplots(figsize=(5.5, 3.6))
            means = []
            curves = [(spec, "policies", spec) for spec in result["policies"]]
            stat = "rate" if metric in result.get("group_rates", ()) else "IQM"
            curves += [
                (g, "groups", f"{g} ({stat} of {len(specs)} runs)")
                for g, specs in result.get("groups", {}).items()
            ]
            for key, table, label in curves:
                ci = np.array([pt[table][key][metric] for pt in sweep["points"]])
                (line,) = ax.plot(x, ci[:, 1], marker="o", ms=3, label=label)
                ax.fill_between(x, ci[:, 0], ci[:, 2], color=line.get_color(), alpha=0.2)
                means.extend(ci[:, 1].tolist())
            means = np.array(means)
            if means.size and np.all(means > 0) and means.max() > 100 * means.min():
                ax.set_yscale("log")  # policies decades apart (a crash beside a cm error)
            xlabel, ylabel = axis_labels(sweep, metric, unit)
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.set_title(
                f"{result['env_id']}: {result['episodes']} episodes per point, "
                f"{int(100 * result['confidence'])} % bootstrap bands",
                fontsize=9,
            )
            ax.legend(fontsize=8)
            fig.tight_layout()
            png = out / f"{_slug(sweep['param'])}__{metric}.png"
            fig.savefig(png, dpi=120)
            plt.close(fig)
            files.append(str(png))
    return files


def format_result(result: dict) -> str:
    """Per sweep, one line per (point, policy or group): return and
    success, each mean (a group: the IQM of the return, the pooled success
    rate) [95 % CI].

    Args:
        result: a :func:`robustness` result.

    Returns:
        The text.
    """
    shown = [m for m in ("return", "success") if m in result["metrics"]]
    lines = []
    for sweep in result["sweeps"]:
        lines.append(
            f"\n{result['env_id']}: {sweep['param']} (episodes {result['seed']}.."
            f"{result['seed'] + result['episodes'] - 1}; mean [95 % CI]"
            + ("; a group: IQM, a 0/1 outcome its pooled rate)" if result.get("groups") else ")")
        )
        groups = result.get("groups", {})
        rows = [(s, "policies", s) for s in result["policies"]]
        rows += [(g, "groups", f"{g} ({len(m)} runs)") for g, m in groups.items()]
        width = max(len(label) for *_, label in rows)
        for pt in sweep["points"]:
            for key, table, label in rows:
                cells = []
                for m in shown:
                    lo, mean, hi = pt[table][key][m]
                    cells.append(f"{m} {mean:.4g} [{lo:.4g}, {hi:.4g}]")
                lines.append(f"  {pt['value']:>10.4g}  {label:<{width}}  " + "   ".join(cells))
    return "\n".join(lines)
