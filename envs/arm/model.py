"""Build the MJCF of the planar n-link arm from the env's keyword arguments.

The shipped file ``assets/planar_arm.xml`` holds the options, visuals, target
marker and camera; this module appends the kinematic chain. The returned XML
string is the single source of physical truth: the env compiles it, and every
model-based controller compiles its own nominal copy from the same string.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ..mjcf import add_uniform_rod, fmt, load_asset, raise_camera

#: Gravity of the vertical-plane variant [m/s^2], along world -y (the arm's
#: plane is then vertical with y up).
GRAVITY = 9.81


def build_arm_xml(
    link_lengths: tuple[float, ...],
    link_masses: tuple[float, ...],
    gravity: bool,
    sim_dt: float,
    target: tuple[float, float],
    show_target_point: bool,
    joint_ranges=None,
) -> str:
    """Return the MJCF (as a string) of a planar arm with uniform-rod links.

    Args:
        link_lengths: l_i [m], one per link.
        link_masses: m_i [kg], one per link.
        gravity: False: horizontal plane (no joint-space gravity); True:
            gravity (0, -GRAVITY, 0) m/s^2, the arm in a vertical plane.
        sim_dt: physics time step [s] (the MJCF's option/timestep).
        target: end-effector target (x, y) [m]; the red target line is
            drawn at x, the target point (task "xy") at (x, y).
        show_target_point: draw the target point (task "xy").
        joint_ranges: (q_min, q_max) [rad] per joint, written as the joints'
            ``range`` with ``limited="false"``: recorded in the model
            (``model.jnt_range``) for viewers and tools, without a hard stop
            (the env's controller keeps the limits).

    Returns:
        The MJCF document, a string.
    """
    root = load_asset(
        __package__, "planar_arm.xml", sim_dt, f"0 {fmt(-GRAVITY) if gravity else '0'} 0"
    )
    world = root.find("worldbody")
    line = world.find("geom[@name='target_line']")
    line.set("pos", f"{fmt(target[0])} 0 -0.15")
    point = world.find("site[@name='target_point']")
    point.set("pos", f"{fmt(target[0])} {fmt(target[1])} 0")
    if show_target_point:
        point.set("rgba", "0.9 0.15 0.15 0.8")
    raise_camera(root, "top", sum(link_lengths))

    parent = world.find("body[@name='base']")
    offset = 0.0
    for i, (length, mass) in enumerate(zip(link_lengths, link_masses), start=1):
        body = ET.SubElement(parent, "body", name=f"link{i}", pos=f"{fmt(offset)} 0 0")
        joint = ET.SubElement(body, "joint", name=f"q{i}", **{"class": "link"})
        if joint_ranges is not None:
            lo, hi = joint_ranges[i - 1]
            joint.set("range", f"{fmt(lo)} {fmt(hi)}")
            joint.set("limited", "false")
        add_uniform_rod(body, f"link{i}", length, mass)
        ET.SubElement(
            body,
            "geom",
            name=f"joint{i}",
            type="cylinder",
            size="0.08 0.06",
            material="joint",
            contype="0",
            conaffinity="0",
            mass="0",
        )
        parent, offset = body, length
    ET.SubElement(
        parent, "site", name="ee", pos=f"{fmt(offset)} 0 0", size="0.06", rgba="0.1 0.7 0.2 1"
    )
    return ET.tostring(root, encoding="unicode")
