"""``ctrlgym/Hexarotor-v0``: a fully actuated hexarotor with tilted rotors.

Six rotors on a hexagon, each tilted about its own arm by ``tilt``
(alternately one way and the other), make the body force point in any
direction: with ``tilt`` > 0 the 6 x 6 map from rotor thrusts to the body
wrench is invertible, so position and attitude can be controlled apart (a
quadrotor's force is always along -b3, so it can hover only level). This is
the fully actuated multirotor of Rajappa, Ryll, Buelthoff & Franchi (2015);
docs/theory.md §4.9 has its equations.

Everything else is :class:`ctrlgym.envs.multirotor.quadrotor.QuadrotorEnv`'s: Lee's
frame (e3 down, b3 down), the tasks, the termination, the keyword options
(but ``vehicle``), the reset options and the reward terms. Added:

- the vehicle: Lee 2010's airframe (m = 4.34 kg, J = diag(0.0820, 0.0845,
  0.1377) kg m^2, c_tf = 8.004e-4 m) with six rotors at its arm length
  d = 0.315 m, rotor i at the angle (i - 1) 60 deg from b1 (counter-clockwise
  seen from above, MuJoCo's body frame), spinning +, -, +, -, +, - (reaction
  torque +c f_i, -c f_i, ... about MuJoCo's body z, i.e. up), rotor i tilted
  about its arm (the radial axis) so that the horizontal part of its thrust
  turns the vehicle the way its reaction torque does;
- the action: six rotor thrusts [N] within ``thrust_limits`` (default
  (0, 2.5 m g / 6): the quadrotor's 2.5 x its level share of m g);
- the wrench matrix ``env.wrench`` (6 x 6, [F; M] in Lee's body frame per
  newton, read from the compiled model: ``multirotor.model.wrench_matrix``),
  ``env.allocation_rank`` and ``env.fully_actuated`` (False at ``tilt`` =
  0, where the rank is 4 and the env warns: it is then an under-actuated
  vehicle like a quadrotor);
- an attitude reference (``attitude``; :mod:`ctrlgym.envs.multirotor.attitude_reference`):
  ``"level"`` (the position reference's yaw, roll = pitch = 0), ``"tilted"``
  (constant ``attitude_roll``, ``attitude_pitch``), ``"sway"`` (a roll and a
  yaw offset of ``sway_amplitude`` moving with ``sway_period``);
- observation: the quadrotor's, then ``R_des`` (9, row by row), ``omega_des``
  Omega_des [rad/s] and ``omega_dot_des`` [rad/s^2] (body rates of R_des,
  R_des^T R_des_dot = hat(Omega_des));
- the reward's attitude term is -w_att Psi(R, R_des), Psi = 1/2 tr(I -
  R_des^T R) = 1 - cos(attitude error angle), yaw included (the
  quadrotor's is the tilt term 1 - b3 . e3); the hover thrust of the
  thrust term is the level hover share m g / (6 cos tilt);
- ``info["att_error"]``: the angle of R_des^T R [rad]; success also needs
  it below 5 deg at the end.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET

import gymnasium as gym
import numpy as np

from .. import options, registration
from ..base import Metric
from ..columns import FLOATS, Elements
from ..mjcf import fmt
from . import attitude_reference as att
from . import quadrotor
from .model import G, wrench_matrix, wrench_rank
from .quadrotor import OBS_LAYOUT, QUAD_OPTIONS, QuadrotorEnv

N_ROTORS = 6
#: default per-rotor thrust limit as a multiple of the level share m g / 6
THRUST_MAX_SHARE_MULTIPLE = 2.5
#: success needs the attitude error angle below this at the end [rad]
ATT_SUCCESS = math.radians(5.0)


def attitude_terms(R, R_des, el: Elements = FLOATS):
    """Psi(R, R_des) = 1/2 tr(I - R_des^T R), the reward's attitude error
    (docs/theory.md), and the attitude error angle acos(1 - Psi) [rad] that
    success reads; written once for the single env (floats) and the native
    batch (``(N,)`` columns, :mod:`ctrlgym.envs.columns`).

    Args:
        R: the attitude's 9 entries, row by row.
        R_des: the desired attitude's 9 entries.
        el: the items' kind.

    Returns:
        ``(Psi, angle [rad])``.
    """
    psi = att.attitude_error_psi(R, R_des)
    return psi, el.acos(1.0 - psi)


def is_success(pos_error, ground_contact, out_of_box, att_error):
    """The quadrotor's success (:func:`ctrlgym.envs.multirotor.quadrotor.is_success`)
    with the attitude within :data:`ATT_SUCCESS` of R_des (floats or arrays
    of worlds).

    Args:
        pos_error: |p - p_des| [m], a float or an array of worlds.
        ground_contact: floor contact (a bool, or a bool array).
        out_of_box: outside the box (a bool, or a bool array).
        att_error: the angle of R_des^T R [rad] (floats or an array).

    Returns:
        A numpy bool (an array of bools for arrays).
    """
    return np.logical_and(
        quadrotor.is_success(pos_error, ground_contact, out_of_box), att_error < ATT_SUCCESS
    )


ATTITUDES = ("level", "tilted", "sway")
ATT_LAYOUT = (("R_des", 9), ("omega_des", 3), ("omega_dot_des", 3))


def build_hexarotor(root: ET.Element, tilt: float, values: dict | None = None) -> None:
    """Replace the quadrotor of the parsed ``assets/quadrotor.xml`` by the
    hexarotor of the module docstring (in place).

    Args:
        root: the parsed asset's root element.
        tilt: each rotor's tilt about its arm [rad].
        values: the plant values ``mass`` [kg], ``J`` (3 principal moments)
            [kg m^2], ``arm_length`` [m], ``c_tf`` [m] that replace the
            airframe's (the plant keyword); None: Lee 2010's.
    """
    body = root.find("worldbody").find("body[@name='quad']")
    inertial = body.find("inertial")
    d, c = 0.315, 8.004e-4  # Lee 2010's arm length [m] and c_tf [m]
    if values is not None:
        inertial.set("mass", fmt(values["mass"]))
        inertial.set("diaginertia", " ".join(fmt(j) for j in values["J"]))
        d, c = float(values["arm_length"]), float(values["c_tf"])
    for el in list(body):
        if el.get("name", "").startswith(("arm", "rotor")):
            body.remove(el)
    camera = body.find("camera")
    body.remove(camera)
    actuators = root.find("actuator")
    for el in list(actuators):
        actuators.remove(el)
    for i in range(1, N_ROTORS + 1):
        gamma = (i - 1) * math.pi / 3
        cg, sg = math.cos(gamma), math.sin(gamma)
        spin = 1.0 if i % 2 else -1.0  # reaction torque +-c f_i about the body's up axis
        # rotating z about the radial axis e_r by alpha gives z cos(alpha) -
        # e_tan sin(alpha): alpha = -spin tilt leans the thrust along spin e_tan,
        # whose moment r x f about z has the sign of the reaction torque
        alpha = -spin * tilt
        quat = (math.cos(alpha / 2), math.sin(alpha / 2) * cg, math.sin(alpha / 2) * sg, 0.0)
        pos = f"{fmt(d * cg)} {fmt(d * sg)} 0"
        ET.SubElement(
            body,
            "geom",
            name=f"arm{i}",
            type="capsule",
            fromto=f"0 0 0 {fmt(d * cg)} {fmt(d * sg)} 0",
            size="0.012",
            material="arm",
            mass="0",
            contype="0",
            conaffinity="0",
        )
        ET.SubElement(
            body,
            "site",
            name=f"rotor{i}",
            pos=pos,
            quat=" ".join(fmt(q) for q in quat),
            size="0.01",
        )
        ET.SubElement(
            body,
            "geom",
            name=f"rotor{i}",
            type="cylinder",
            pos=f"{fmt(d * cg)} {fmt(d * sg)} 0.025",
            quat=" ".join(fmt(q) for q in quat),
            size="0.1 0.004",
            material="front" if i == 1 else "rotor",
            mass="0",
            contype="0",
            conaffinity="0",
        )
        ET.SubElement(
            actuators,
            "general",
            name=f"thrust{i}",
            site=f"rotor{i}",
            gear=f"0 0 1 0 0 {fmt(spin * c)}",
        )
    body.append(camera)


O = options
HEXA_OPTIONS = O.merge(
    [o for o in QUAD_OPTIONS if o.name != "vehicle"],
    (
        O.Option(
            "thrust_limits",
            None,
            "N",
            O.optional(O.pair(-O.MAX_ACTION, O.MAX_ACTION, "N")),
            "(f_min, f_max) per rotor; None: (0, 2.5 m g / 6)",
        ),
        O.Option(
            "tilt",
            math.radians(30.0),
            "rad",
            O.real(0.0, math.pi / 3),
            "each rotor's tilt about its arm (alternating); 0: under-actuated (rank 4)",
        ),
        O.Option(
            "attitude",
            "level",
            "",
            O.choice(*ATTITUDES),
            "the attitude reference R_des: 'level' (the reference's yaw), 'tilted' "
            "(constant attitude_roll, attitude_pitch), 'sway' (roll and yaw offset "
            "sway_amplitude sin(2 pi t / sway_period), sin(pi t / sway_period))",
        ),
        O.Option(
            "attitude_roll",
            math.radians(10.0),
            "rad",
            O.real(-math.pi / 3, math.pi / 3),
            "roll phi of the 'tilted' attitude (R_des = Rz(psi) Ry(theta) Rx(phi))",
        ),
        O.Option(
            "attitude_pitch",
            math.radians(10.0),
            "rad",
            O.real(-math.pi / 3, math.pi / 3),
            "pitch theta of the 'tilted' attitude",
        ),
        O.Option(
            "sway_amplitude",
            math.radians(8.0),
            "rad",
            O.real(0.0, math.pi / 4),
            "amplitude of the 'sway' roll and yaw offset",
        ),
        O.Option(
            "sway_period", 4.0, "s", O.real(1e-3), "period of the 'sway' roll (at least 1 ms)"
        ),
        O.Option(
            "w_att",
            1.0,
            "-",
            O.nonneg(O.MAX_WEIGHT),
            "weight of -Psi(R, R_des) = -(1 - cos(attitude error))",
        ),
    ),
)


class HexarotorEnv(QuadrotorEnv):
    """Fully actuated hexarotor; see the module docstring (and
    :class:`~ctrlgym.envs.multirotor.quadrotor.QuadrotorEnv` for what it shares)."""

    env_id = registration.HEXA_ID
    OPTIONS = HEXA_OPTIONS
    SUCCESS = (
        "still flying at the end of the episode (no floor contact, inside the box, "
        "not diverged) within 5 cm of the reference (|p - p_des| < 0.05 m) and within "
        "5 deg of the attitude reference"
    )
    METRICS = QuadrotorEnv.METRICS + (
        Metric(
            "rms_att_error", "rad", "RMS attitude error angle over the episode", "att_error", "rms"
        ),
    )
    VARIANTS = {
        "default": {},
        "tilted-hover": {"attitude": "tilted"},
        "circle-sway": {"task": "circle", "attitude": "sway"},
        "minsnap": {"task": "minsnap"},
        "recovery": {"task": "recovery", "thrust_limits": (-200.0, 200.0)},
        "motor-lag-wind": {"motor_tau": 0.02, "wind": (1.0, 0.0, 0.0), "gust": 0.5},
        "untilted": {"tilt": 0.0},
    }

    def _configure(self, cfg) -> str:
        self.tilt = cfg["tilt"]
        self.attitude = cfg["attitude"]
        self._att_args = {
            "level": (),
            "tilted": (cfg["attitude_roll"], cfg["attitude_pitch"]),
            "sway": (cfg["sway_amplitude"], cfg["sway_period"]),
        }[self.attitude]
        return super()._configure({**cfg, "vehicle": "default"})

    def _set_airframe(self, root, values) -> None:
        root.set("model", "hexarotor")
        build_hexarotor(root, self.tilt, values)

    def _hover_thrust(self) -> float:
        """m g / (6 cos tilt) [N]: the equal thrusts that hold it level."""
        return self.params["m"] * G / (N_ROTORS * math.cos(self.tilt))

    def _default_thrust_limits(self) -> tuple[float, float]:
        return 0.0, THRUST_MAX_SHARE_MULTIPLE * self.params["m"] * G / N_ROTORS

    def _setup(self) -> None:
        super()._setup()
        self.wrench = wrench_matrix(self.model)
        self.allocation_rank = wrench_rank(self.wrench)
        self.fully_actuated = self.allocation_rank == 6
        if not self.fully_actuated:
            warnings.warn(
                f"{self.env_id}: tilt={self.tilt!r} rad gives a wrench matrix of rank "
                f"{self.allocation_rank}: the rotors push along b3 only, so the vehicle is "
                "under-actuated like a quadrotor (no lateral body force; use se3)",
                UserWarning,
                stacklevel=2,
            )
        i = sum(k for _, k in OBS_LAYOUT)
        for name, k in ATT_LAYOUT:
            self.obs_slices[name] = slice(i, i + k)
            i += k
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (i,), np.float64)
        self.attitude_reference = {"level": att.Level, "tilted": att.Tilted, "sway": att.Sway}[
            self.attitude
        ](*self._att_args)
        self._att_psi = 0.0

    def attitude_des(self, t: float | None = None):
        """(R_des, Omega_des, Omega_des_dot) at time t [s] (default: now).

        Args:
            t: the time [s] (None: ``data.time``).

        Returns:
            ``(R_des (3, 3), Omega_des (3,) [rad/s], Omega_des_dot (3,)
                [rad/s^2])``.
        """
        t = self.data.time if t is None else t
        return att.attitude_des(self.attitude_reference, t, self.reference.yaw(t))

    def _observe(self):
        obs, info = super()._observe()
        s = self.obs_slices
        ref = att.attitude_des_flat(
            self.attitude_reference, info["time"], obs[s["yaw_des"]].tolist()
        )
        self._att_psi, info["att_error"] = attitude_terms(obs[s["R"]].tolist(), ref[:9])
        obs = np.concatenate([obs, ref])
        self._obs_sq = (obs, self._obs_sq[1])
        return obs, info

    def _attitude_cost(self, obs) -> float:
        """The attitude term's error Psi(R, R_des) = 1/2 tr(I - R_des^T R):
        the quadrotor's reward with this in place of 1 - b3 . e3 (its crash
        cost-to-go included)."""
        if self._obs_sq[0] is obs:
            return self._att_psi
        s = self.obs_slices
        return att.attitude_error_psi(obs[s["R"]].tolist(), obs[s["R_des"]].tolist())

    def _is_success(self, info) -> bool:
        return is_success(
            info["pos_error"], info["ground_contact"], info["out_of_box"], info["att_error"]
        )
