"""Test-wide settings: headless rendering, one torch thread; RL runs shared
by the tests of a session (``trained_run``); the helpers the test modules
share (``from conftest import REPO, train_py, finite_info``).

A module- or session-scoped fixture is computed once per xdist worker. Tests
that share an expensive one (the soak, the arm experiment, the site, the
wheel, a batch of subprocesses) carry ``pytest.mark.xdist_group(NAME)``, and
``pyproject.toml`` runs ``--dist loadgroup``: one worker runs the group, the
fixture is computed once, and the other worker takes the remaining tests.
The three tests that start Ray are one group too (``ray``): one Ray instance
at a time on the two cores. A group is handed out before the single tests,
and tests marked ``starts_first`` lead the single ones (see
:func:`pytest_collection_modifyitems`)."""

import gc
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Before MuJoCo is first imported: EGL renders without a display.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: the repository's root and its tests folder (the plugins' home: pendulum_plugin)
REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


def subprocess_env(**extra) -> dict:
    """The environment of a ``train.py`` subprocess: this one's, unbuffered,
    with the tests folder on ``PYTHONPATH`` (so that ``--gym-packages
    pendulum_plugin`` imports), plus ``extra``."""
    path = [str(TESTS)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=os.pathsep.join(path), **extra)


def train_py(*args, cwd=None, timeout=600, env=None):
    """``python train.py ARGS`` in a fresh process (in ``cwd``, default the
    repository; ``env`` default :func:`subprocess_env`), its output captured."""
    return subprocess.run(
        [sys.executable, str(REPO / "train.py"), *map(str, args)],
        cwd=cwd or REPO,
        env=env or subprocess_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def finite_info(info) -> bool:
    """No float and no float array of ``info`` is NaN or infinite."""
    for v in info.values():
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.isfinite(v).all():
            return False
    return True


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """``trained_run(train, env_id, algo, **kwargs) -> (run_dir, record)``:
    ``train(env_id, algo, run_dir=..., progress=False, log=<quiet>, **kwargs)``
    (``ctrlgym``'s RL ``train``, passed in by the test) runs once per session
    for the same arguments; later calls return the same run directory. Tests
    read it; one that changes a run works on a copy (``shutil.copytree``)."""
    runs: dict = {}

    def get(train, env_id, algo, **kwargs):
        key = (env_id, algo, repr(sorted(kwargs.items())))
        if key not in runs:
            run = tmp_path_factory.mktemp("run") / algo
            record = train(env_id, algo, run_dir=run, progress=False, log=lambda m: None, **kwargs)
            runs[key] = (run, record)
        return runs[key]

    return get


def pytest_collection_modifyitems(config, items):
    """Tests marked ``starts_first`` (the few that take minutes: the Ray
    sweeps, the long reproductions) are moved to the front, order kept
    otherwise. pytest-xdist hands tests out in collection order, so a long
    test collected last would keep one worker busy after the other ran out
    of work; started first, the rest of the suite fills in beside it."""
    items.sort(key=lambda item: item.get_closest_marker("starts_first") is None)


def pytest_configure(config):
    """In a process that runs tests: one torch thread (two make SB3 13-20x
    slower on the 2-core test machine) and the envs registered. The xdist
    controller of ``-n 2`` runs none, and skips the 3 s of these imports."""
    if config.getoption("numprocesses", None) and not hasattr(config, "workerinput"):
        return
    # a learn() without a logger of its own makes an empty SB3-<time> folder in the
    # temporary directory (SB3's configure); the tests' all go into one, removed at the end
    if "SB3_LOGDIR" not in os.environ:
        config._sb3_logdir = os.environ["SB3_LOGDIR"] = tempfile.mkdtemp(prefix="ctrlgym-sb3-")
    import torch

    torch.set_num_threads(1)
    import ctrlgym  # noqa: F401  (registers the envs)

    gc.freeze()


def pytest_unconfigure(config):
    """Remove the SB3 log folder :func:`pytest_configure` made, if it did."""
    folder = getattr(config, "_sb3_logdir", None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


def pytest_collection_finish(session):
    """Once the test modules are imported, their objects (torch's, JAX's,
    MuJoCo's: a few million) are moved out of the garbage collector's view
    (:func:`gc.freeze`). They live for the whole session anyway; a full
    collection otherwise walks all of them, in every test that allocates
    enough to trigger one, and five times when pytest's unraisable-exception
    plugin cleans up at the session's end."""
    gc.freeze()
