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

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable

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
    """Pose of an ``<origin xyz=".." rpy=".."/>`` element (identity when absent).

    Parameters
    ----------
    element : xml.etree.ElementTree.Element or None
        The element holding the origin.
    what : str, optional
        Its tag.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        The pose.
    """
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


def _tree(root: ET.Element, where: str) -> tuple[dict[str, ET.Element], list[str]]:
    """``(joint by child link, links)`` of a URDF, checked to be a tree: every joint names a parent
    and a child among the ``<link>`` elements, no link is the child of two joints, there is one
    root link (the child of none) and no kinematic cycle (every link reaches the root)."""
    links = [link.get("name", "") for link in root.findall("link")]
    known = set(links)
    by_child: dict[str, ET.Element] = {}
    for joint in root.findall("joint"):
        jname = joint.get("name")
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise ConfigurationError(f"{where}: joint {jname!r} lacks parent or child")
        for role, link in (("parent", parent.get("link", "")), ("child", child.get("link", ""))):
            if known and link not in known:
                raise ConfigurationError(f"{where}: joint {jname!r}: its {role} link {link!r} is not a <link>")
        name = child.get("link", "")
        if name in by_child:
            raise ConfigurationError(f"{where}: link {name!r} is the child of two joints, "
                                     f"{by_child[name].get('name')!r} and {jname!r} (a URDF is a tree)")
        by_child[name] = joint
    links = links or sorted(set(by_child) | {j.find("parent").get("link", "") for j in by_child.values()})  # type: ignore[union-attr]
    if not links:
        raise ConfigurationError(f"{where}: no <link> and no <joint>: not a robot")
    roots = [name for name in links if name not in by_child]
    if len(roots) != 1:
        # no root: every link is a child, so following parents must loop; report the cycle
        raise ConfigurationError(f"{where}: the links must form one tree with one root link, "
                                 f"found roots {roots}" + ("" if roots else f"; {_cycle(by_child, links[0])}"))
    for name in links:
        _cycle(by_child, name, where)
    return by_child, links


def _parent(joint: ET.Element) -> str:
    return joint.find("parent").get("link", "")  # type: ignore[union-attr]


def _cycle(by_child: dict[str, ET.Element], link: str, where: str | None = None) -> str:
    """Follow the parents of ``link``: raise (``where`` given) or describe a kinematic cycle."""
    seen: list[str] = []
    while link in by_child:
        if link in seen:
            loop = seen[seen.index(link):] + [link]
            text = "kinematic cycle " + " -> ".join(loop)
            if where is not None:
                raise ConfigurationError(f"{where}: {text} (a URDF is a tree)")
            return text
        seen.append(link)
        link = _parent(by_child[link])
    return ""


def _chain(root: ET.Element, base: str | None, tip: str | None, where: str) -> list[ET.Element]:
    """Joint elements from ``base`` to ``tip`` (root link and the single leaf by default)."""
    by_child, links = _tree(root, where)
    parents = {_parent(joint) for joint in by_child.values()}
    for role, name in (("tip", tip), ("base", base)):
        if name is not None and name not in links:
            raise ConfigurationError(f"{where}: {role} link {name!r} is not a link of the URDF")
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
        link = _parent(joint)
    if base is not None and link != base:
        raise ConfigurationError(f"{where}: link {base!r} is not an ancestor of {tip!r}")
    return chain[::-1]


def _limit_reader(element: ET.Element, jname: str, where: str) -> Callable[[str, float], float]:
    """``get(field, default)``: the number in ``<limit field="..">`` of joint ``jname``, ``default``
    when the element or the attribute is absent; a text that is not a number, or NaN, is refused
    naming the joint and the field."""
    limit = element.find("limit")

    def get(key: str, default: float) -> float:
        text = None if limit is None else limit.get(key)
        if text is None:
            return default
        try:
            value = float(text)
        except ValueError:
            raise ConfigurationError(f"{where}: joint {jname!r}: limit {key} = {text!r} is not a number") from None
        if math.isnan(value):
            raise ConfigurationError(f"{where}: joint {jname!r}: limit {key} = {text!r} is not a number")
        return value

    return get


def _bound(value: float, key: str, jname: str, where: str) -> float:
    """A speed or effort bound: ``0`` (the placeholder of many published URDFs) and an absent one
    both mean "no limit given" (``inf``); a negative one is refused."""
    if value < 0:
        raise ConfigurationError(f"{where}: joint {jname!r}: limit {key} = {value} must be >= 0 (0: not given)")
    return math.inf if value == 0 else value


def load_urdf(source: str | Path, tip: str | None = None, base: str | None = None,
              acceleration: Any = np.inf, name: str | None = None) -> SerialArm:
    """A :class:`SerialArm` from the chain of a URDF file (or XML string) from ``base`` to ``tip``.

    Position bounds come from ``<limit lower upper>`` (``+-inf`` for continuous joints), speed and
    effort from ``velocity`` and ``effort``. A missing ``velocity`` or ``effort``, and the
    placeholder ``"0"`` that many published URDFs carry, mean "no limit given": the bound is then
    ``inf`` (the arm's drive does not limit that joint's speed; a controller that needs a finite
    speed bound must get it from elsewhere). A limit that is not a number (or NaN), a negative speed
    or effort, or non-finite or crossed position bounds are refused with a
    :class:`~mpcvs.errors.ConfigurationError` naming the joint and the field. The links must form
    one tree (one root, no link the child of two joints, every joint's links declared): a kinematic
    cycle is reported, never followed.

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

    Returns
    -------
    SerialArm
        The arm of the chain, with its limits.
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
        get = _limit_reader(element, jname, where)
        if jtype == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
        else:
            lower.append(get("lower", 0.0))
            upper.append(get("upper", 0.0))
            if not (math.isfinite(lower[-1]) and math.isfinite(upper[-1]) and lower[-1] <= upper[-1]):
                raise ConfigurationError(f"{where}: joint {jname!r}: limit lower = {lower[-1]}, upper = "
                                         f"{upper[-1]}: need finite numbers with lower <= upper")
        velocity.append(_bound(get("velocity", np.inf), "velocity", jname, where))
        effort.append(_bound(get("effort", np.inf), "effort", jname, where))
    if not joints:
        raise ConfigurationError(f"{where}: no actuated joint between {base!r} and {tip!r}")
    n = len(joints)
    limits = JointLimits.create(n, lower, upper, velocity, acceleration,
                                None if all(np.isinf(effort)) else effort)
    return SerialArm(name or root.get("name", "urdf-arm"), joints, limits,
                     source=f"URDF {where}", tool=pending)
