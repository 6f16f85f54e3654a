"""Helpers shared by the MJCF builders of the envs (``arm.model``,
``fjr.model``, ``multirotor.quadrotor``): the assets (each plant's
``assets/`` folder) are templates that the builders parse, set and extend,
then serialise; the resulting string is the model.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from importlib import resources

#: The world cameras have a 45 degree vertical field of view; one is raised to
#: this many times the arm's reach so that the whole workspace is in view.
CAMERA_HEIGHT_PER_REACH = 1.15 / math.tan(math.radians(22.5))


def fmt(x: float) -> str:
    """A number as an MJCF attribute value (``repr`` of the float: exact).

    Args:
        x: the number (an int, float or numpy scalar).

    Returns:
        ``repr(float(x))``.
    """
    return repr(float(x))


def load_asset(package: str, name: str, sim_dt: float, gravity: str | None = None) -> ET.Element:
    """The root of ``assets/<name>`` of the plant's ``package``, with
    option/timestep = ``sim_dt`` and, if given, option/gravity = ``gravity``.

    Args:
        package: the plant's package (e.g. ``ctrlgym.envs.arm``).
        name: the asset's file name in its ``assets/`` folder.
        sim_dt: the physics step [s].
        gravity: the gravity attribute's text, e.g. ``"0 -9.81 0"`` [m/s^2]
            (None: the asset's own).

    Returns:
        The parsed root element (``<mujoco>``).
    """
    root = ET.fromstring(resources.files(package).joinpath(f"assets/{name}").read_text())
    option = root.find("option")
    option.set("timestep", fmt(sim_dt))
    if gravity is not None:
        option.set("gravity", gravity)
    return root


def raise_camera(root: ET.Element, camera: str, reach: float) -> None:
    """Put the world camera ``camera`` above the origin, high enough to see a
    workspace of radius ``reach``.

    Args:
        root: the model's root element.
        camera: the name of a camera of its worldbody.
        reach: the workspace radius [m].
    """
    root.find("worldbody").find(f"camera[@name='{camera}']").set(
        "pos", f"0 0 {fmt(CAMERA_HEIGHT_PER_REACH * reach)}"
    )


def add_uniform_rod(body: ET.Element, name: str, length: float, mass: float) -> None:
    """The inertial and the visible geom of a uniform rod along the body's x
    axis, starting at its origin. The rod's own axis carries a token inertia
    (1e-6 of the others): it never turns about it.

    Args:
        body: the ``<body>`` element to add them to.
        name: the geom's name.
        length: the rod's length [m].
        mass: its mass [kg].
    """
    i_zz = mass * length**2 / 12.0  # about its centre [kg m^2]
    ET.SubElement(
        body,
        "inertial",
        pos=f"{fmt(length / 2)} 0 0",
        mass=fmt(mass),
        diaginertia=f"{fmt(1e-6 * max(i_zz, 1e-9))} {fmt(i_zz)} {fmt(i_zz)}",
    )
    ET.SubElement(body, "geom", name=name, fromto=f"0 0 0 {fmt(length)} 0 0", **{"class": "link"})
