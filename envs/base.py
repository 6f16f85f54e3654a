"""Thin base class shared by the ctrlgym envs: timing, action checks, rendering.

A subclass builds its MuJoCo model, defines its spaces and implements
``_physics_step`` (one step of ``sim_dt`` with the action held), ``_get_obs``,
``_reset_state`` and ``_step_info``. This class owns what every env must do the
same way (DESIGN.md §3):

- ``action_dt`` must be an integer multiple of ``sim_dt``;
- an action of the wrong shape, of a non-real dtype (strings, complex,
  booleans, objects; a Python int beyond float64) or with NaN/inf raises
  ``ValueError`` naming the env and the value, before anything is touched;
  finite out-of-range
  actions are clipped to the Box and ``info["clipped_fraction"]`` says how
  many entries were;
- a step whose state becomes non-finite or faster than ``max_qvel``, or
  during which MuJoCo flags an instability (its ``mjWARN_BAD*`` warnings,
  on which it resets the state by itself), is undone and ends the episode with ``terminated=True`` and
  ``info["diverged"]=True``, so no NaN ever leaves the env. Undone means the
  state and the inputs (time, qpos, qvel, act, ctrl, qfrc_applied,
  xfrc_applied) are those before the step. The instability counters in
  ``data.warning`` are cleared at the start of every step (so they count
  that step's warnings): MuJoCo's own reset clears them too, and comparing
  with a count from before would miss a second blow-up of the same episode;
- ``render_mode`` ``"rgb_array"`` (``mujoco.Renderer``, headless via EGL)
  and ``"human"`` (``mujoco.viewer``, needs a display);
- pickling drops the renderer and re-binds the cached views of ``MjData``.
"""

from __future__ import annotations

import math
import numbers
import os

import gymnasium as gym
import mujoco
import numpy as np


#: Most physics steps per action: more is a unit slip (action_dt in ms) or a
#: sim_dt far below what any model here needs, and one ``step`` would run for
#: minutes inside a single MuJoCo call; refused instead of hanging.
MAX_SUBSTEPS = 100_000


def substeps(sim_dt: float, action_dt: float, env_name: str) -> int:
    """Number of physics steps per action; raises if not an integer in
    [1, MAX_SUBSTEPS]."""
    for name, value in (("sim_dt", sim_dt), ("action_dt", action_dt)):
        if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                and math.isfinite(value) and value > 0):
            raise ValueError(f"{env_name}: {name} must be a positive number of seconds, got {value!r}")
    ratio = action_dt / sim_dt
    if not ratio <= MAX_SUBSTEPS + 0.5:
        raise ValueError(
            f"{env_name}: action_dt={action_dt!r} s / sim_dt={sim_dt!r} s = {ratio:.3g} physics "
            f"steps per action, more than {MAX_SUBSTEPS}"
        )
    k = round(ratio)
    if k < 1 or abs(k * sim_dt - action_dt) > 1e-9 * action_dt:
        raise ValueError(
            f"{env_name}: action_dt={action_dt!r} s must be an integer multiple of "
            f"sim_dt={sim_dt!r} s (ratio {action_dt / sim_dt:.6g})"
        )
    return int(k)


def _require_display(env_name: str) -> None:
    """Raise a clear error if no window can be opened (MuJoCo's viewer would
    otherwise abort the whole process from C when GLFW fails)."""
    import warnings

    import glfw

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ok = glfw.init()
    if not ok:
        raise RuntimeError(
            f"{env_name}: render_mode='human' needs a display (none found: "
            f"DISPLAY={os.environ.get('DISPLAY')!r}); use render_mode='rgb_array' "
            "for headless rendering, or run under a virtual display (xvfb-run)"
        )


class MujocoControlEnv(gym.Env):
    """Common machinery; see the module docstring."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    #: set by subclasses: env id used in error messages
    env_id = "ctrlgym"

    def __init__(self, xml: str, sim_dt: float, action_dt: float, render_mode,
                 width: int, height: int, camera: str, max_qvel: float):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"{self.env_id}: render_mode={render_mode!r} is not one of "
                f"{self.metadata['render_modes'] + [None]}"
            )
        for name, v in (("width", width), ("height", height)):
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise ValueError(f"{self.env_id}: {name} must be an int in [16, 4096], got {v!r}")
        if not (isinstance(max_qvel, (int, float)) and max_qvel > 0):
            raise ValueError(f"{self.env_id}: max_qvel must be > 0, got {max_qvel!r}")
        self.n_substeps = substeps(sim_dt, action_dt, self.env_id)
        self.sim_dt, self.action_dt = float(sim_dt), float(action_dt)
        self.mjcf = xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        if abs(self.model.opt.timestep - self.sim_dt) > 1e-15:
            raise ValueError(f"{self.env_id}: the MJCF's timestep "
                             f"{self.model.opt.timestep} differs from sim_dt={sim_dt}")
        self.data = mujoco.MjData(self.model)
        self.render_mode = render_mode
        self.width, self.height, self.camera = width, height, camera
        self.max_qvel = float(max_qvel)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.action_dt)))
        self._renderer = None
        self._viewer = None

    # --- actions --------------------------------------------------------

    def _check_action(self, action) -> tuple[np.ndarray, float]:
        """Validate and clip; returns (clipped action, fraction clipped)."""
        space = self.action_space
        try:
            raw = np.asarray(action)
            kind = raw.dtype.kind
            if kind == "O" and all(isinstance(x, numbers.Real) and not isinstance(x, bool)
                                   for x in raw.flat):
                kind = "f"  # e.g. a list holding a Python int too large for int64
            if kind not in "iuf":
                raise TypeError(f"dtype {raw.dtype}")
            a = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{self.env_id}: action {action!r} is not an array of real "
                             f"numbers ({exc})") from None
        if a.shape != space.shape:
            raise ValueError(
                f"{self.env_id}: action must have shape {space.shape}, got shape "
                f"{a.shape}: {action!r}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"{self.env_id}: action must be finite, got {a.tolist()!r}")
        clipped = np.clip(a, space.low, space.high)
        frac = float(np.count_nonzero(clipped != a)) / a.size if a.size else 0.0
        return clipped, frac

    # --- divergence -----------------------------------------------------

    #: indices of MuJoCo's instability warnings in ``data.warning.number``
    _UNSTABLE = np.array([int(w) for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)])

    def _warnings(self) -> int:
        """MuJoCo's count of instability warnings (it auto-resets on them);
        ``data.warning.number`` is a live view of the counters."""
        return int(self.data.warning.number[self._UNSTABLE].sum())

    def _state_ok(self) -> bool:
        d = self.data
        # NaN fails the comparison, so this also catches non-finite velocities
        fast = float(np.abs(d.qvel).max()) if d.qvel.size else 0.0
        return (fast <= self.max_qvel and bool(np.isfinite(d.qpos).all())
                and self._warnings() == 0)

    def _save_state(self):
        d = self.data
        d.warning.number[self._UNSTABLE] = 0
        return (d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(),
                d.qfrc_applied.copy(), d.xfrc_applied.copy())

    def _finish_physics(self, saved) -> bool:
        """After an action's substeps: undo a diverged step (back to ``saved``),
        otherwise bring the derived quantities to the final state; count the
        step. Returns whether it diverged."""
        diverged = not self._state_ok()
        if diverged:
            self._restore_state(saved)
        else:
            self._refresh()
        self._steps += 1
        return diverged

    def _refresh(self) -> None:
        """Derived quantities at the current state (for obs, contacts, render)."""
        mujoco.mj_forward(self.model, self.data)

    def _truncated(self, terminated: bool) -> bool:
        """Episode-length truncation, and the human viewer's frame."""
        if self.render_mode == "human":
            self.render()
        return (not terminated) and self._steps >= self._max_steps

    def _restore_state(self, saved) -> None:
        d = self.data
        d.time, d.qpos[:], d.qvel[:], d.act[:] = saved[0], saved[1], saved[2], saved[3]
        d.ctrl[:], d.qfrc_applied[:], d.xfrc_applied[:] = saved[4], saved[5], saved[6]
        d.qacc[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, d)

    # --- rendering ------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                f"{self.env_id}: render() called without a render_mode; pass "
                "render_mode='rgb_array' or 'human' to gym.make"
            )
            return None
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._renderer.update_scene(self.data, camera=self.camera)
            return self._renderer.render()
        if self._viewer is None:
            _require_display(self.env_id)
            from mujoco import viewer as mj_viewer

            self._viewer = mj_viewer.launch_passive(
                self.model, self.data, show_left_ui=False, show_right_ui=False
            )
            self._viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._viewer.cam.fixedcamid = self.model.camera(self.camera).id
        self._viewer.sync()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # --- pickling -------------------------------------------------------

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_viewer"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def _bind(self) -> None:
        """Re-create cached views of ``self.data`` (after unpickling)."""
