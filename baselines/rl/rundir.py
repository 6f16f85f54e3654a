"""The files of a run directory, written so that a kill never corrupts one.

A run directory holds everything of one run::

    config.yaml            the run record: algo, env, seed, resolved hyperparameters,
                           status (running, trained, done, interrupted or failed, then
                           with error: type, message, during, step), steps, training
                           time, versions
    env_spec.json          the training env as a Gymnasium EnvSpec (EnvSpec.to_json):
                           env id and keywords, and the action map (LearnerAction)
                           in additional_wrappers; gym.make(EnvSpec.from_json(text))
    model.zip              the final model (also written when a run is interrupted)
    vecnormalize.pkl       observation/reward normalisation statistics (if used)
    monitor/<i>.monitor.csv  episode returns and lengths of training env i (env reward units;
                           world i of the native batch when n_envs > 1: vec.BatchMonitor)
    logs/part<k>/          SB3's progress.csv and TensorBoard events, one part per (re)start
    checkpoints/           step_<N>.zip (+ _vecnormalize.pkl, + _replay_buffer.pkl
                           off-policy) every ``checkpoint_freq`` steps; latest.json
                           points at the newest complete one (written last, atomically)
    eval/                  eval.json, eval_returns.png, eval_rollout.png of the
                           evaluation at the end against the env's analytic policies

Every file is written to a temporary name and renamed (:func:`atomic_save`),
so a kill at any moment leaves the previous checkpoint intact. Reading a run
(:func:`read_record`, :func:`model_files`) needs neither torch nor SB3.
:func:`checkpoints` lists the complete checkpoints newest first, also when
``latest.json`` is damaged, so a resume can fall back to an older one.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import numpy as np
import yaml

from .config import ConfigError, safe_load

ENV_SPEC = "env_spec.json"


class TrainingInterrupted(Exception):
    """Raised after an interrupted run has been saved (exit code 130)."""

    def __init__(self, run_dir, step):
        super().__init__(
            f"interrupted at step {step}; saved. Continue with: "
            f"python train.py train --resume {run_dir}"
        )
        self.run_dir, self.step = run_dir, step


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a ``.tmp`` file beside it, then
    renamed).

    Args:
        path: the file.
        text: its content.
    """
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def atomic_save(save, path: Path) -> None:
    """``save(tmp_path)`` then rename onto ``path``.

    Args:
        save: a function writing the file at the path it is given (e.g.
            ``model.save``).
        path: the final file.
    """
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    save(tmp)
    os.replace(tmp, path)


def default_run_dir(env_id: str, algo: str, seed: int) -> Path:
    """The run directory of a run without ``--run-dir``:
    ``runs/<algo>-<env>-s<seed>-<date>-<time>``.

    Args:
        env_id: the env id (``ctrlgym/Quadrotor-v0`` gives ``quadrotor``).
        algo: the algorithm.
        seed: the run's seed.

    Returns:
        The relative path.
    """
    short = env_id.split("/")[-1].split("-v")[0].lower()
    return Path("runs") / f"{algo}-{short}-s{seed}-{time.strftime('%Y%m%d-%H%M%S')}"


def write_record(run_dir: Path, record: dict) -> None:
    """Write the run record as ``config.yaml`` (atomically).

    Args:
        run_dir: the run directory.
        record: the run record (numpy scalars and tuples are written as plain
            YAML).
    """
    atomic_write_text(
        run_dir / "config.yaml",
        yaml.safe_dump(_plain(record), sort_keys=False, default_flow_style=None),
    )


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, str):  # also str subclasses such as torch's version string
        return str(x)
    return x


def run_path(run_dir) -> Path:
    """``run_dir`` as a ``Path``; anything but a ``str`` or ``os.PathLike`` is a
    ``TypeError`` naming the argument and the value.

    Args:
        run_dir: the run directory.

    Returns:
        ``Path(run_dir)``.

    Raises:
        TypeError: if ``run_dir`` is not a path.
    """
    try:
        return Path(run_dir)
    except TypeError:
        raise TypeError(
            f"run_dir must be a path (str or os.PathLike), got {run_dir!r} "
            f"({type(run_dir).__name__})"
        ) from None


def read_text(path: Path) -> str:
    """The text of a run directory's file ``path``; a directory in its place,
    an unreadable file or one that is not UTF-8 is a ``ConfigError`` naming it.

    Args:
        path: the file.

    Returns:
        Its text.

    Raises:
        ConfigError: naming ``path``.
    """
    if path.is_dir():
        raise ConfigError(f"{path} is a directory, not a file")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path} is not UTF-8 text ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path} cannot be read ({exc.strerror or exc})") from None


def _yaml_error(path: Path, exc: yaml.YAMLError) -> str:
    """One line on why ``path`` did not load with ``yaml.safe_load``."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
    if isinstance(exc, yaml.constructor.ConstructorError):
        return (
            f"{path}: refused{where}: {problem} (a run record is plain YAML, read with "
            "yaml.safe_load, which constructs no Python objects; nothing was run)"
        )
    return f"{path} is not valid YAML{where}: {problem}"


def read_record(run_dir: str | Path) -> dict:
    """The run record of ``run_dir`` (``config.yaml``): a mapping with the
    string fields ``algo`` and ``env_id`` (and, if present, the mapping
    ``hyperparams``). A file that is not such a record is a ``ConfigError``
    naming it and the field; ``yaml.safe_load`` reads it, so a Python tag
    (``!!python/object``) is refused, never constructed.

    Args:
        run_dir: the run directory.

    Returns:
        The record.

    Raises:
        ConfigError: naming the file and the field.
        TypeError: if ``run_dir`` is not a path.
    """
    run_dir = run_path(run_dir)
    path = run_dir / "config.yaml"
    if not path.exists():
        raise ConfigError(f"{run_dir} is not a run directory (no config.yaml)")
    text = read_text(path)
    try:
        record = safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(_yaml_error(path, exc)) from None
    if not isinstance(record, dict):
        raise ConfigError(
            f"{path} is not a ctrlgym run config (a mapping with algo and env_id), "
            f"got {type(record).__name__}"
        )
    for field in ("algo", "env_id"):
        if field not in record:
            raise ConfigError(f"{path} is not a ctrlgym run config (no field {field})")
        if not isinstance(record[field], str):
            raise ConfigError(f"{path}: field {field} must be a string, got {record[field]!r}")
    if "hyperparams" in record and not isinstance(record["hyperparams"], dict):
        raise ConfigError(
            f"{path}: field hyperparams must be a mapping, got {record['hyperparams']!r}"
        )
    return record


def latest_checkpoint(run_dir: str | Path) -> dict | None:
    """The entry of ``checkpoints/latest.json`` (None if there is no checkpoint);
    a damaged file is a ``ConfigError`` naming it.

    Args:
        run_dir: the run directory.

    Returns:
        The entry (``step``, ``model`` and, if saved, ``vecnormalize``,
            ``replay_buffer``, ``time``, ``train_seconds``), or None.

    Raises:
        ConfigError: if ``latest.json`` is not JSON, lacks an int ``step`` or
            a str ``model``, or names a file outside its directory.
    """
    latest = run_path(run_dir) / "checkpoints" / "latest.json"
    if not latest.exists():
        return None
    try:
        entry = json.loads(read_text(latest))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{latest} is damaged (not JSON: {exc})") from None
    if (
        not isinstance(entry, dict)
        or not isinstance(entry.get("step"), int)
        or not isinstance(entry.get("model"), str)
    ):
        raise ConfigError(f"{latest} is damaged (no step and model entry)")
    for key in ("model", "vecnormalize", "replay_buffer"):
        name = entry.get(key)
        if key in entry and not _is_file_name(name):
            raise ConfigError(
                f"{latest} is damaged (entry {key!r} must be a file name in "
                f"{latest.parent}, got {name!r})"
            )
    return entry


def _is_file_name(name) -> bool:
    """A bare file name (no directory part), as a checkpoint entry names its files."""
    return isinstance(name, str) and name not in ("", ".", "..") and Path(name).name == name


def checkpoints(
    run_dir: str | Path, vecnormalize: bool, replay_buffer: bool, warn=None
) -> list[dict]:
    """The checkpoints of a run, newest first, as ``latest.json`` entries: the
    one ``latest.json`` points at, then the older ones beside it that have
    every file (``vecnormalize``, ``replay_buffer``: whether the run writes
    them). If ``latest.json`` is damaged, ``warn(message)`` is told and all
    complete checkpoints on disk are listed. Nothing here checks the files'
    contents (loading does).

    Args:
        run_dir: the run directory.
        vecnormalize: the run saves normalisation statistics.
        replay_buffer: the run saves a replay buffer (off-policy).
        warn: called with a message when ``latest.json`` is damaged, or None.

    Returns:
        The entries, newest first (step files newer than ``latest.json``'s
            are left out).
    """
    ck = Path(run_dir) / "checkpoints"
    try:
        latest = latest_checkpoint(run_dir)
    except ConfigError as exc:
        if warn is not None:
            warn(f"{exc}; using the checkpoint files beside it")
        latest = None
    steps = set()
    for p in ck.glob("step_*.zip"):
        m = re.fullmatch(r"step_(\d+)\.zip", p.name)
        if m:
            steps.add(int(m.group(1)))
    out = [latest] if latest is not None else []
    for n in sorted(steps, reverse=True):
        if latest is not None and n >= latest["step"]:
            continue  # newer than latest.json: written while it was killed, or stale
        entry = {"step": n, "model": f"step_{n}.zip"}
        if vecnormalize:
            entry["vecnormalize"] = f"step_{n}_vecnormalize.pkl"
        if replay_buffer:
            entry["replay_buffer"] = f"step_{n}_replay_buffer.pkl"
        if all(
            (ck / entry[k]).exists()
            for k in ("model", "vecnormalize", "replay_buffer")
            if k in entry
        ):
            out.append(entry)
    return out


def model_files(run_dir: str | Path) -> tuple[Path, Path]:
    """(model, normalisation statistics) of a run: ``model.zip`` and
    ``vecnormalize.pkl``, or the newest checkpoint's if the run never
    finished (the statistics path may not exist: no normalisation). A
    directory in the place of either, or a file that ``latest.json`` names
    but that is missing, is a ``ConfigError`` naming it; the contents are
    checked by loading them.

    Args:
        run_dir: the run directory.

    Returns:
        ``(model path, statistics path)``.

    Raises:
        ValueError: if the run has neither ``model.zip`` nor a checkpoint.
        ConfigError: for a damaged ``latest.json``, a file it names that is
            missing, or a directory in a file's place.
    """
    run_dir = run_path(run_dir)
    model_path, norm_path = run_dir / "model.zip", run_dir / "vecnormalize.pkl"
    if not model_path.exists():
        entry = latest_checkpoint(run_dir)
        if entry is None:
            raise ValueError(f"{run_dir} has neither model.zip nor a checkpoint")
        latest = run_dir / "checkpoints" / "latest.json"
        model_path = run_dir / "checkpoints" / entry["model"]
        norm_path = run_dir / "checkpoints" / entry.get("vecnormalize", "none")
        for key, path in (("model", model_path), ("vecnormalize", norm_path)):
            if key in entry and not path.exists():
                raise ConfigError(f"{latest} names {key} {entry[key]!r}, but {path} is missing")
    for path in (model_path, norm_path):
        if path.is_dir():
            raise ConfigError(f"{path} is a directory, not a file")
    return model_path, norm_path


def missing_dirs(path) -> list[Path]:
    """``path`` and those of its parents that do not exist yet (outermost
    first): what creating ``path`` makes, for :func:`remove_empty`.

    Args:
        path: a directory about to be created.

    Returns:
        The directories that do not exist yet, outermost first.
    """
    missing, p = [], Path(path)
    while not p.exists() and not p.is_symlink() and p != p.parent:
        missing.insert(0, p)
        p = p.parent
    return missing


def remove_empty(dirs) -> None:
    """Remove those of ``dirs`` (from :func:`missing_dirs`) that are still
    empty, innermost first; stop at the first that is not.

    Args:
        dirs: the directories of :func:`missing_dirs`.
    """
    for d in reversed(list(dirs)):
        try:
            d.rmdir()
        except OSError:
            return
