"""The compiled parts of ctrlgym, in one shared library.

- ``csrc/arm_loop.c`` runs the physics step of
  :func:`ctrlgym.envs.arm.task_space.physics_step` for all substeps of an action
  (``RedundantArmEnv(backend="compiled")``);
- ``csrc/batch.c`` steps N worlds of one model per call, with the undo on
  divergence and the gathering of what the observation needs
  (:mod:`ctrlgym.envs.vector.base`, under each env's native batch, Gymnasium's
  ``vector_entry_point``).

Both use MuJoCo's public C API on the model and data that the Python
bindings own. The library is compiled on first use with the system C
compiler (``CC`` or ``cc``; OpenMP for the batch's threads) against the
headers and library shipped in the installed ``mujoco`` wheel, and cached in
``$CTRLGYM_CACHE`` (default ``~/.cache/ctrlgym``) under a name that hashes
the sources and the MuJoCo version. There is no silent fallback: without a
compiler, asking for either is a clear ``RuntimeError`` (the arm's default
``backend="auto"`` is the C loop wherever it runs the configured law:
:func:`ctrlgym.envs.arm.redundant_arm.resolve_backend`).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import mujoco


def _cache_dir() -> Path:
    return Path(os.environ.get("CTRLGYM_CACHE", Path.home() / ".cache" / "ctrlgym"))


SOURCES = ("arm_loop.c", "batch.c")


@functools.lru_cache(maxsize=1)
def load_library() -> ctypes.CDLL:
    """Compile (once) and load the shared library of :data:`SOURCES`."""
    srcs = {n: resources.files(__package__).joinpath("csrc", n).read_text() for n in SOURCES}
    src = "".join(srcs.values())
    mj_dir = Path(mujoco.__file__).parent
    libs = sorted(mj_dir.glob("libmujoco.so*")) + sorted(mj_dir.glob("libmujoco*.dylib"))
    if not libs or not (mj_dir / "include" / "mujoco" / "mujoco.h").exists():
        raise RuntimeError(f"backend='compiled': no MuJoCo headers/library in {mj_dir}")
    lib = libs[0]
    tag = hashlib.sha256((src + mujoco.__version__ + str(lib)).encode()).hexdigest()[:16]
    out = _cache_dir() / f"ctrlgym_{tag}.so"
    if not out.exists():
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if not cc:
            raise RuntimeError(
                "backend='compiled' and the native vector envs need a C compiler "
                "(set CC or install gcc); use backend='numpy' and "
                "vectorization_mode='sync' otherwise"
            )
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
            c_files = []
            for name, text in srcs.items():
                c_files.append(Path(tmp) / name)
                c_files[-1].write_text(text)
            tmp_out = Path(tmp) / out.name
            cmd = [
                cc,
                "-O2",
                "-shared",
                "-fPIC",
                "-std=c99",
                "-fopenmp",
                f"-I{mj_dir / 'include'}",
                *map(str, c_files),
                "-o",
                str(tmp_out),
                str(lib),
                f"-Wl,-rpath,{mj_dir}",
                "-lm",
            ]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(
                    f"compiling ctrlgym's C sources {', '.join(SOURCES)} failed:\n{r.stderr}"
                )
            os.replace(tmp_out, out)  # atomic: concurrent builders are safe
    return ctypes.CDLL(str(out))


#: doubles after the arm loop's 8 nv of scratch: its saturation record
#: [smallest task-acceleration factor, smallest tau_null factor, clipped]
ARM_RECORD = 3
#: then its joint-limit record: [highest-priority level scaled (-1: none),
#: violated, smallest acceleration factor, smallest null factor], then one
#: saturated flag per joint (ARM_LIMIT_RECORD + nv doubles)
ARM_LIMIT_RECORD = 4


def arm_work_size(nv: int) -> int:
    """Doubles of the arm loop's ``work`` buffer (``csrc/arm_loop.c``).

    Args:
        nv: the arm's degrees of freedom.

    Returns:
        8 nv of scratch + :data:`ARM_RECORD` + :data:`ARM_LIMIT_RECORD` + nv.
    """
    return 8 * nv + ARM_RECORD + ARM_LIMIT_RECORD + nv


def arm_records(work, nv: int):
    """Views of the (torque, joint-limit) records in an arm ``work`` buffer
    (one row, or rows of a batch).

    Args:
        work: the ``work`` buffer, ``(arm_work_size(nv),)`` or ``(N,
            arm_work_size(nv))``.
        nv: the arm's degrees of freedom.

    Returns:
        ``(torque record, joint-limit record)``: views of the last axis'
            :data:`ARM_RECORD` and :data:`ARM_LIMIT_RECORD` + nv doubles.
    """
    t = 8 * nv
    return work[..., t : t + ARM_RECORD], work[..., t + ARM_RECORD :]


def load_arm_loop():
    """The arm's C loop (``ctrlgym_arm_steps``) as a ctypes function."""
    fn = load_library().ctrlgym_arm_steps
    fn.restype = ctypes.c_double
    fn.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    return fn


@functools.lru_cache(maxsize=1)
def load_batch():
    """``(step, gather, save_size, out_size)``: the batch functions of
    ``csrc/batch.c`` as ctypes functions."""
    lib = load_library()
    P, I, D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    step = lib.ctrlgym_batch_step
    step.restype = None
    step.argtypes = [P, P, I, I, I, I, P, I, P, I, P, I, I, I, D, P, P, P, P, P]
    gather = lib.ctrlgym_batch_gather
    gather.restype = None
    gather.argtypes = [P, P, I, I, I, I, P, P]
    sizes = []
    for name in ("ctrlgym_save_size", "ctrlgym_out_size"):
        f = getattr(lib, name)
        f.restype, f.argtypes = I, [P]
        sizes.append(f)
    return step, gather, sizes[0], sizes[1]
