"""Scenario files: TOML tables read and validated field by field into a :class:`Scenario`.

:func:`load_scenario` validates every field and raises :class:`~mpcvs.errors.ScenarioError`
naming the file, the field and the value at fault.

The TOML layout (every table but ``camera``, ``target``, ``initial`` and ``desired`` optional)::

    name = "square-general"
    description = "..."
    controllers = ["ibvs-current", "pbvs"]      # what `mpcvs run` compares by default

    [camera]          # fx, fy, u0, v0 [, skew] -- or focal_length, pixel_density, principal_point
    focal_length = 0.008
    pixel_density = [102400, 102400]
    principal_point = [512, 512]
    width = 1024
    height = 1024

    [target]          # points = [[x, y, z], ...] in the target frame -- or shape = "square", side --
                      # or shape = "circle", radius [, samples = 8] (the contour, plane z = 0)
    shape = "square"  # optional: twist = [vx, vy, vz, wx, wy, wz], a constant motion of the target
    side = 0.2

    [initial]         # cMo: translation and one of rpy_deg / thetau_deg -- or pixels (pose by PnP)
    translation = [0.05, -0.04, 0.9]
    rpy_deg = [0, 0, 40]

    [desired]
    translation = [0, 0, 0.6]

    [simulation]      # dt, duration, tolerance_px, max_depth, camera_plane, stop_on_lost
    [noise]           # pixel_std, depth_error, focal_error, principal_point_error, seed
    [constraints]     # fields of mpcvs.Constraints
    [task]            # features = ["points"] (registered names or "package.module:Name", or tables
                      # with options: [{name = "ellipse-circle", radius = 0.1}])
    [estimation]      # depth = "true" | "desired" | "homography" | "filter" | a constant (m);
                      # pose = "pnp" | "oracle" | "homography"; distance = "desired" | d* (m);
                      # depth_guess = "desired" | a constant (m): the filter's initial guess

    [sensor]          # kind = "ideal" | "image", detector = "apriltag" | "dots" | "klt", renderer =
                      # "planar" | "mujoco", imaging and timing fields (read_sensor below)

    [robot]           # optional: an arm moves the camera (eye-in-hand) or the target (eye-to-hand)
    model = "panda"   # "planar-2r" | "ur5" | "panda" -- or urdf = "path.urdf" [, tip, base_link]
    mounting = "eye-in-hand"          # or "eye-to-hand"
    initial_joints = [0, -0.3, ...]   # rad (m); [initial] is then the cMo they give, and the
                                      # target is placed accordingly
    desired_joints = [...]            # optional: the goal cdMo is what these joints give
                                      # (then no [desired] table)
    [robot.camera]    # eMc (eye-in-hand) or bMc (eye-to-hand): translation, rpy_deg / thetau_deg
    plant = "mujoco"  # in [robot], optional: the arm simulated by MuJoCo (default "kinematic")
    [robot.mujoco]    # optional (mpcvs.world.mujoco_plant.MujocoSettings): timestep, kp, kv, gravity,
                      # compensation; a user's MJCF: mjcf = "path.xml", joints = [...], flange,
                      # camera, target (names in the MJCF), texture = "apriltag" | "dots"

    [rig]             # optional, instead of [robot]: what carries the camera (mpcvs.rigs)
    kind = "mobile-base"              # "free" | "eye-in-hand" | "eye-to-hand" | "mobile-base" |
                                      # "package.module:Name" (a Rig subclass of the user's)
    initial_state = [0, 0, 0, 0.2]    # the rig's state at the start; [initial] is the cMo it gives
                                      # and the target is placed accordingly (Rig.placed)
    desired_state = [1, 0.2, 0, 0]    # optional: the goal cdMo is what this state gives (then no [desired])
    max_speed = 0.4                   # any other key: a keyword of the rig (MobileBasePan's limits)
    # kind = "eye-in-hand" / "eye-to-hand" takes the fields of [robot] (model, initial_joints ...)
"""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..constraints import Constraints
from ..errors import ConfigurationError, GeometryError, MpcvsError, ScenarioError
from ..features.base import FEATURES
from ..robots import load_urdf, panda, planar_2r, ur5
from ..rigs import MOUNTINGS, FreeCamera, MountedArm, Rig, rig_class
from ..world.image_sensor import DETECTORS, RENDERERS, SENSOR_KINDS, SensorSettings
from ..world.render import Imaging
from ..world.timing import CameraTiming
from .fields import Table
from .scenario import Estimation, Noise, Scenario, SimulationSettings, circle_target, pose, square_target

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_scenario", "scenario_from_dict"]

#: The fields of a ``[constraints]`` table: those of :class:`~mpcvs.constraints.Constraints`.
CONSTRAINT_FIELDS = tuple(f.name for f in fields(Constraints))


def _read_camera(t: Table) -> PinholeCamera:
    width = t.integer("width", positive=True)
    height = t.integer("height", positive=True)
    skew = t.number("skew", 0.0)
    if t.has("focal_length") or t.has("pixel_density"):
        f = t.number("focal_length", positive=True)
        density = t.array("pixel_density", shape=(2,))
        if (density <= 0).any():
            t.fail("pixel_density", "must be > 0")
        principal = t.array("principal_point", shape=(2,))
        cam = PinholeCamera.from_physical(f, (density[0], density[1]), (principal[0], principal[1]),
                                          width, height, skew)
    else:
        cam = PinholeCamera(fx=t.number("fx", positive=True), fy=t.number("fy", positive=True),
                            u0=t.number("u0"), v0=t.number("v0"), width=width, height=height, skew=skew)
    t.done()
    return cam


def _read_target(t: Table) -> tuple[np.ndarray, np.ndarray]:
    if t.has("points"):
        points = t.array("points", shape=(None, 3))
        if points.shape[0] < 3:
            t.fail("points", "needs at least 3 points")
    elif t.string("shape", choices=("square", "circle")) == "circle":
        points = _built(t, circle_target, radius=t.number("radius", positive=True),
                        samples=t.integer("samples", 8, minimum=3))
    else:
        points = square_target(t.number("side", positive=True))
    twist = t.array("twist", np.zeros(6), shape=(6,))
    t.done()
    return points, twist


def _built(t: Table, make: Any, **kwargs: Any) -> Any:
    """``make(**kwargs)``, its ConfigurationError turned into a ScenarioError of the field it names
    (``"<field> = <value>: <reason>"``, the field given as ``<table>.<key>`` or as the ``key`` of
    table ``t``), or of table ``t``."""
    try:
        return make(**kwargs)
    except ConfigurationError as exc:
        text = str(exc)
        name, _, rest = text.partition(" = ")
        key = name.rpartition(".")[2] if name.startswith(f"{t.path}.") else name
        if key in t.data and ": " in rest:
            raise ScenarioError(f"{t.path}.{key}", t.data[key], rest.split(": ", 1)[1], t.source) from None
        if key.isidentifier() and rest.startswith("None: "):  # a field the table does not give
            raise ScenarioError(f"{t.path}.{key}", None, rest[len("None: "):], t.source) from None
        raise ScenarioError(t.path, t.data, text, t.source) from None


def _read_estimation(t: Table) -> Estimation:
    """The ``[estimation]`` table, checked by :class:`~mpcvs.sim.scenario.Estimation`."""
    estimation = _built(t, Estimation, **{f.name: t.raw(f.name, getattr(Estimation, f.name))
                                          for f in fields(Estimation)})
    t.done()
    return estimation


def _read_task(t: Table) -> tuple[Any, ...]:
    features = t.raw("features", ["points"])
    if not isinstance(features, list) or not features or \
            not all(isinstance(f, str) or (isinstance(f, dict) and isinstance(f.get("name"), str)) for f in features):
        t.fail("features", "must be a non-empty list of feature names, 'package.module:Name' specs or "
                           "tables {name = ..., <options>}")
    t.done()
    return tuple(_feature_from_table(t, f) if isinstance(f, dict) else f for f in features)


def _feature_from_table(t: Table, entry: dict[str, Any]) -> Any:
    """A feature set built with options: ``{name = "ellipse-circle", radius = 0.1}`` (a registered
    name or ``"package.module:Name"``)."""
    options = {k: v for k, v in entry.items() if k != "name"}
    try:
        return FEATURES.build(entry["name"], "feature", kwargs=options)
    except ConfigurationError as exc:
        t.fail("features", str(exc))


def _read_pose(t: Table, target: np.ndarray, camera: PinholeCamera, notes: dict[str, Any]) -> np.ndarray:
    if t.has("pixels"):
        from ..vision import estimate_pose

        pixels = t.array("pixels", shape=(target.shape[0], 2))
        try:
            cMo, residual = estimate_pose(target, pixels, camera)
        except GeometryError as exc:
            t.fail("pixels", str(exc))
        tolerance = t.number("max_reprojection_px", 2.0, positive=True)
        if residual > tolerance:
            t.fail("pixels", f"no pose of the target reprojects within {tolerance} px "
                             f"(best: {residual:.2f} px)")
        notes[f"{t.path}_reprojection_px"] = residual
        t.done()
        return cMo
    translation = t.array("translation", shape=(3,))
    rpy = t.array("rpy_deg", None, shape=(3,))
    thetau = t.array("thetau_deg", None, shape=(3,))
    if rpy is not None and thetau is not None:
        t.fail("thetau_deg", "give rpy_deg or thetau_deg, not both")
    t.done()
    return pose(translation, rpy_deg=rpy, thetau_deg=thetau)


def _read_constraints(t: Table) -> Constraints:
    """The ``[constraints]`` table: its values as given (lists as tuples), checked once, by
    :class:`~mpcvs.constraints.Constraints`, whose errors name the table's field."""
    kwargs = {name: t.raw(name) for name in CONSTRAINT_FIELDS if not t.absent(name, None)}
    t.done()
    return _built(t, Constraints, **{k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()})


#: The arm models a scenario names in ``robot.model``.
ARM_MODELS = {"planar-2r": planar_2r, "ur5": ur5, "panda": panda}


def _read_mujoco(t: Table) -> Any:
    """The :class:`~mpcvs.world.mujoco_plant.MujocoSettings` of a ``[robot.mujoco]`` table."""
    from ..world.mujoco_plant import MujocoSettings
    from ..world.mujoco_scene import PANDA_MJCF, MjcfArm

    arm: dict[str, Any] = {}
    if t.has("mjcf"):
        path = Path(t.string("mjcf"))
        arm["path"] = Path(t.source).parent / path if t.source is not None and not path.is_absolute() else path
    if t.has("joints"):
        joints = t.raw("joints")
        if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
            t.fail("joints", "must be a list of joint names")
        arm["joints"] = tuple(joints)
    for key in ("flange", "camera", "target"):
        if t.has(key):
            arm[key] = t.string(key)
    if t.has("texture"):
        arm["texture"] = t.string("texture", choices=("apriltag", "dots"))
    if "path" in arm and arm["path"] != PANDA_MJCF and "joints" not in arm:
        t.fail("mjcf", "a user's MJCF needs its joints named (robot.mujoco.joints)")
    kwargs = {"timestep": t.number("timestep", MujocoSettings.timestep, positive=True),
              "gravity": t.boolean("gravity", True), "compensation": t.boolean("compensation", True),
              "kp": t.array("kp", None, shape=(None,)), "kv": t.array("kv", None, shape=(None,))}
    t.done()
    return _built(t, lambda **kw: MujocoSettings(arm=MjcfArm(**arm), **kw), **kwargs)


def _read_robot(t: Table, cMo: np.ndarray, mounting: str | None = None
                ) -> tuple[Rig, np.ndarray, np.ndarray | None, Any]:
    """``(rig, initial joints, desired joints or None, physics settings or None)`` of a ``[robot]``
    table (or of a ``[rig]`` table of an arm ``mounting``); the target is placed where the camera
    sees it at ``cMo`` for the initial joints."""
    if t.has("urdf"):
        path = Path(t.string("urdf"))
        if t.source is not None and not path.is_absolute():
            path = Path(t.source).parent / path
        try:
            arm = load_urdf(path, tip=t.string("tip", None), base=t.string("base_link", None))
        except MpcvsError as exc:
            t.fail("urdf", str(exc))
    else:
        arm = ARM_MODELS[t.string("model", choices=tuple(ARM_MODELS))]()
    mounting = mounting or t.string("mounting", choices=MOUNTINGS)
    q0 = t.array("initial_joints", shape=(arm.dof,))
    qd = t.array("desired_joints", None, shape=(arm.dof,))
    for key, q in (("initial_joints", q0), ("desired_joints", qd)):
        if q is not None and not arm.within_limits(q):
            t.fail(key, f"outside the joint limits of {arm.name} ({arm.limits.lower.tolist()} .. "
                        f"{arm.limits.upper.tolist()})")
    camera = t.table("camera", required=True)
    translation = camera.array("translation", shape=(3,))
    rpy = camera.array("rpy_deg", None, shape=(3,))
    thetau = camera.array("thetau_deg", None, shape=(3,))
    if rpy is not None and thetau is not None:
        camera.fail("thetau_deg", "give rpy_deg or thetau_deg, not both")
    camera.done()
    mount = pose(translation, rpy_deg=rpy, thetau_deg=thetau)
    physics = None
    if t.string("plant", "kinematic", choices=("kinematic", "mujoco")) == "mujoco":
        physics = _read_mujoco(t.table("mujoco"))
    elif t.has("mujoco"):
        t.fail("mujoco", "needs robot.plant = 'mujoco'")
    t.done()
    try:
        rig = MountedArm.placed(arm, mounting, mount, q0, cMo)
    except ConfigurationError as exc:
        raise ScenarioError(t.path, t.data, str(exc), t.source) from None
    return rig, q0, qd, physics


def _read_rig(t: Table, cMo: np.ndarray) -> tuple[Rig, np.ndarray | None, np.ndarray | None, Any]:
    """``(rig, initial state, desired state or None, physics settings or None)`` of a ``[rig]``
    table (module docstring)."""
    kind = t.string("kind")
    if kind in MOUNTINGS:
        t.used.add("kind")
        return _read_robot(t, cMo, mounting=kind)
    try:
        cls = rig_class(kind)
    except ConfigurationError as exc:
        t.fail("kind", str(exc))
    if cls is FreeCamera:
        t.done()
        return FreeCamera(), None, None, None
    x0 = t.array("initial_state", shape=(None,))
    xd = t.array("desired_state", None, shape=(x0.size,))
    parameters = {key: t.raw(key) for key in list(t.data) if key not in ("kind", "initial_state", "desired_state")}
    t.done()
    try:
        return cls.placed(x0, cMo, **parameters), x0, xd, None
    except TypeError as exc:
        raise ScenarioError(t.path, t.data, f"{kind}: {exc}", t.source) from None
    except ConfigurationError as exc:
        raise ScenarioError(t.path, t.data, str(exc), t.source) from None


def scenario_from_dict(data: dict[str, Any], name: str = "scenario", source: str | None = None) -> Scenario:
    """Build and validate a :class:`Scenario` from the parsed TOML tables (see module docstring).

    Parameters
    ----------
    data : dict
        The tables, as ``tomllib`` reads a scenario file.
    name : str, optional
        The scenario's name when the tables give none.
    source : str, optional
        The file they came from, for the messages.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        Naming the file, the dotted field and the value.
    """
    root = Table(data, "", source)
    name = root.string("name", name)
    if not name.strip():
        root.fail("name", "must be a non-empty string")
    description = root.string("description", "")
    controllers = root.raw("controllers", list(Scenario.controllers))
    if not isinstance(controllers, list) or not controllers or \
            not all(isinstance(c, str) and c.strip() for c in controllers):
        root.fail("controllers", "must be a non-empty list of non-empty controller specs")
    repeated = sorted({c for c in controllers if controllers.count(c) > 1})
    if repeated:
        root.fail("controllers", f"{repeated[0]!r} is given twice (each controller once: its runs are named by it)")
    # the names are resolved by the registry when the controllers are built (make_comparison)
    camera = _read_camera(root.table("camera", required=True))
    target, target_twist = _read_target(root.table("target", required=True))
    notes: dict[str, Any] = {}
    initial = _read_pose(root.table("initial", required=True), target, camera, notes)
    rig: Rig = FreeCamera()
    state = desired_joints = physics = None
    if root.has("robot") and root.has("rig"):
        root.fail("rig", "give a [rig] or a [robot] table, not both")
    if root.has("robot"):
        rig, state, desired_joints, physics = _read_robot(root.table("robot"), initial)
    elif root.has("rig"):
        rig, state, desired_joints, physics = _read_rig(root.table("rig"), initial)
    if desired_joints is not None:
        if root.has("desired"):
            root.fail("desired", "give the rig's desired joints or state or a [desired] table, not both")
        desired = rig.camera_target(desired_joints)
        notes["desired_joints"] = desired_joints.tolist()
    else:
        desired = _read_pose(root.table("desired", required=True), target, camera, notes)

    # the values as given: each settings class checks its own fields, named (one check each)
    sim = root.table("simulation")
    simulation = _built(sim, SimulationSettings, **{f.name: sim.raw(f.name, getattr(SimulationSettings, f.name))
                                                    for f in fields(SimulationSettings)})
    sim.done()
    nz = root.table("noise")
    noise = _built(nz, Noise, **{f.name: nz.raw(f.name, getattr(Noise, f.name)) for f in fields(Noise)})
    nz.done()
    constraints = _read_constraints(root.table("constraints"))
    features = _read_task(root.table("task"))
    estimation = _read_estimation(root.table("estimation"))
    sensor = read_sensor(root.table("sensor"))
    root.done()
    return Scenario(name=name, camera=camera, target_points=target, initial_pose=initial,
                    desired_pose=desired, simulation=simulation, noise=noise,
                    constraints=constraints, features=features, estimation=estimation,
                    target_twist=target_twist, controllers=tuple(controllers),
                    description=description, notes=notes, source=source, rig=rig,
                    initial_state=state, physics=physics, sensor=sensor)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file (TOML).

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Returns
    -------
    Scenario
        The validated scenario, named after the file unless it names itself.

    Raises
    ------
    ScenarioError
        Naming the file, the field and the value (a missing or unreadable file, invalid TOML, a
        malformed field).
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError("<file>", source, f"cannot be read: {exc.strerror}", source) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError("<file>", source, f"is not UTF-8 text (byte {exc.start}: {exc.reason})", source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("<file>", source, f"is not valid TOML: {exc}", source) from None
    try:
        return scenario_from_dict(data, name=path.stem, source=source)
    except ScenarioError:
        raise
    except MpcvsError as exc:
        raise ScenarioError("<scenario>", path.stem, str(exc), source) from None


def read_sensor(t: Table) -> SensorSettings:
    """The scenario's ``[sensor]`` table, field by field::

        [sensor]
        kind = "image"            # "ideal" (default) | "image"
        renderer = "planar"       # "planar" (default) | "mujoco" (an arm rig; mpcvs.world.mujoco_sensor)
        detector = "apriltag"     # "apriltag" | "dots" | "klt"
        tag_id = 0
        dot_radius = 0.01         # m (dots; default a sixth of the smallest point distance)
        exposure = 1000.0         # electrons from white
        gain = 0.2                # grey levels per electron
        background = 0.5          # reflectance behind the target
        blur_sigma = 0.0          # px
        read_noise = 0.0          # electrons
        shot_noise = false
        supersample = 2
        frame_rate = 30.0         # Hz (default: one frame per control period)
        latency_frames = 0
        jitter = 0.0              # s
        drop_rate = 0.0
    """
    def fields(cls: type, names: tuple[str, ...]) -> dict[str, object]:
        return {name: t.raw(name, getattr(cls, name)) for name in names}

    kind = t.string("kind", "ideal", choices=SENSOR_KINDS)
    detector = t.string("detector", "apriltag", choices=DETECTORS)
    renderer = t.string("renderer", "planar", choices=RENDERERS)
    imaging_names = ("exposure", "gain", "background", "blur_sigma", "read_noise", "shot_noise", "supersample")
    timing_names = ("frame_rate", "latency_frames", "jitter", "drop_rate")
    try:
        imaging = Imaging(**fields(Imaging, imaging_names))
        timing = CameraTiming(**fields(CameraTiming, timing_names))
        settings = SensorSettings(kind=kind, detector=detector, renderer=renderer, tag_id=t.raw("tag_id", 0),
                                  dot_radius=t.raw("dot_radius", None), imaging=imaging, timing=timing)
    except ConfigurationError as exc:
        name, _, rest = str(exc).partition(" = ")
        value, _, reason = rest.partition(": ")
        raise ScenarioError(name, t.data.get(name.rpartition(".")[2], value), reason, t.source) from None
    t.done()
    return settings
