r"""Serial chains from URDF files, parsed with the standard library (``xml.etree``).

Each URDF joint is the pose of its ``<origin>`` followed by the joint motion about (revolute,
continuous) or along (prismatic) its ``<axis>`` (ROS URDF specification, ``joint`` element):

.. math:: {}^{parent}M_{child}(q) = T(xyz)\,R_z(\text{yaw})R_y(\text{pitch})R_x(\text{roll})\;J(q),

which is a :class:`~mpcvs.robots.joints.Joint` with ``pre`` the origin and ``post = I``; fixed
joints are folded into the neighbouring constants. The same FK and Jacobian kernels then serve
DH and URDF arms. Defaults of the specification: origin zero, axis (1, 0, 0), lower = upper = 0;
``continuous`` joints have no position bound. URDF has no acceleration bound: pass one.

Why no third-party back end: of the candidates, ``adam-robotics`` 0.5.0 installs but imports
only after ``liecasadi`` (an undeclared dependency) is added; ``urdf2casadi`` resolves to 1.0.0
and gives FK only (no limits object, no eJe); the ``pin`` wheels carry no ``pinocchio.casadi``
interface. Parsing joints needs none of them.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from ..geometry import rotation_from_rpy
from .arm import JointLimits, SerialArm
from .joints import Joint

__all__ = ["load_urdf", "urdf_origin"]

_ACTUATED = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}


def _floats(text: str | None, default: tuple[float, ...], what: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = np.array([float(t) for t in text.split()], dtype=float)
    except ValueError as exc:
        raise ConfigurationError(f"URDF {what}: cannot read numbers from {text!r}") from exc
    if values.shape != (len(default),) or not np.all(np.isfinite(values)):
        raise ConfigurationError(f"URDF {what}: expected {len(default)} finite numbers, got {text!r}")
    return values


def urdf_origin(element: ET.Element | None, what: str = "origin") -> np.ndarray:
    """Pose of an ``<origin xyz=".." rpy=".."/>`` element (identity when absent)."""
    pose = np.eye(4)
    if element is None:
        return pose
    xyz = _floats(element.get("xyz"), (0.0, 0.0, 0.0), f"{what} xyz")
    rpy = _floats(element.get("rpy"), (0.0, 0.0, 0.0), f"{what} rpy")
    pose[:3, :3] = rotation_from_rpy(*rpy)
    pose[:3, 3] = xyz
    return pose


def _read_root(source: str | Path) -> tuple[ET.Element, str]:
    text = str(source)
    try:
        if text.lstrip().startswith("<"):
            return ET.fromstring(text), "URDF string"
        return ET.parse(text).getroot(), text
    except (ET.ParseError, OSError) as exc:
        raise ConfigurationError(f"cannot read URDF {text[:80]!r}: {exc}") from exc


def _chain(root: ET.Element, base: str | None, tip: str | None, where: str) -> list[ET.Element]:
    """Joint elements from ``base`` to ``tip`` (root link and the single leaf by default)."""
    by_child: dict[str, ET.Element] = {}
    parents: set[str] = set()
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise ConfigurationError(f"{where}: joint {joint.get('name')!r} lacks parent or child")
        by_child[child.get("link", "")] = joint
        parents.add(parent.get("link", ""))
    links = [link.get("name", "") for link in root.findall("link")] or list(by_child)
    if tip is None:
        leaves = [name for name in links if name in by_child and name not in parents]
        if len(leaves) != 1:
            raise ConfigurationError(f"{where}: name the tip link, the tree has leaves {leaves}")
        tip = leaves[0]
    chain: list[ET.Element] = []
    link = tip
    while link in by_child and link != base:
        joint = by_child[link]
        chain.append(joint)
        link = joint.find("parent").get("link", "")  # type: ignore[union-attr]
    if base is not None and link != base:
        raise ConfigurationError(f"{where}: link {base!r} is not an ancestor of {tip!r}")
    return chain[::-1]


def load_urdf(source: str | Path, tip: str | None = None, base: str | None = None,
              acceleration: Any = np.inf, name: str | None = None) -> SerialArm:
    """A :class:`SerialArm` from the chain of a URDF file (or XML string) from ``base`` to ``tip``.

    Parameters
    ----------
    source : path or str
        A URDF file, or the XML text itself.
    tip, base : str, optional
        Link names; default the single leaf and the root of the tree.
    acceleration : float or (n,) array
        Joint acceleration bounds (URDF has none).
    name : str, optional
        Arm name (default the ``<robot name>``).

    Position bounds come from ``<limit lower upper>`` (``+-inf`` for continuous joints), speed and
    effort from ``velocity`` and ``effort``; a missing velocity is ``inf``.
    """
    root, where = _read_root(source)
    joints: list[Joint] = []
    lower, upper, velocity, effort = [], [], [], []
    pending = np.eye(4)  # fixed transforms since the last actuated joint
    for element in _chain(root, base, tip, where):
        jname, jtype = element.get("name", ""), element.get("type", "")
        origin = urdf_origin(element.find("origin"), f"joint {jname!r} origin")
        if jtype == "fixed":
            pending = pending @ origin
            continue
        if jtype not in _ACTUATED:
            raise ConfigurationError(f"{where}: joint {jname!r} of type {jtype!r} is not supported "
                                     "(revolute, continuous, prismatic, fixed)")
        if element.find("mimic") is not None:
            raise ConfigurationError(f"{where}: mimic joint {jname!r} is not supported")
        axis = _floats(element.find("axis").get("xyz") if element.find("axis") is not None
                       else None, (1.0, 0.0, 0.0), f"joint {jname!r} axis")
        joints.append(Joint(_ACTUATED[jtype], axis, pending @ origin, np.eye(4), 0.0, jname))
        pending = np.eye(4)
        limit = element.find("limit")
        get = (lambda key, default: float(limit.get(key, default))) if limit is not None else (
            lambda key, default: float(default))
        if jtype == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
        else:
            lower.append(get("lower", 0.0))
            upper.append(get("upper", 0.0))
        velocity.append(get("velocity", np.inf))
        effort.append(get("effort", np.inf))
    if not joints:
        raise ConfigurationError(f"{where}: no actuated joint between {base!r} and {tip!r}")
    n = len(joints)
    limits = JointLimits.create(n, lower, upper, velocity, acceleration,
                                None if all(np.isinf(effort)) else effort)
    return SerialArm(name or root.get("name", "urdf-arm"), joints, limits,
                     source=f"URDF {where}", tool=pending)
