"""The common model from outside: a feature set, a controller and OCP terms defined here, without
editing mpcvs; plants that saturate like a drive; one random stream per noise source; estimators;
cache keys derived from the builders' arguments; the import graph: no cycle, and no module of a
lower layer importing a higher one (:data:`LAYERS`)."""

from __future__ import annotations

import numpy as np
import pytest

import mpcvs
from mpcvs.backend import ops_for
from mpcvs.compiled import fingerprint
from mpcvs.controller import Command, Controller, Observation, ServoTask
from mpcvs.errors import ConfigurationError, ScenarioError
from mpcvs.features import FeatureSet, View, point_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp, transform_points
from mpcvs.mpc import Nmpc, QpMpc
from mpcvs.registry import make_controller
from mpcvs.sim.loader import scenario_from_dict


class CentroidArea(FeatureSet):
    r"""The centroid of the points and the log of the area of their polygon (shoelace formula),
    :math:`s = (\bar x, \bar y, \ln a)`, :math:`a = \tfrac12 \sum_i (x_i y_{i+1} - x_{i+1} y_i)`;
    its interaction matrix is :math:`L = \partial s / \partial(x, y)\; L_{points}` (chain rule)."""

    name = "centroid-area"
    needs = frozenset({"depth"})

    def dimension(self, n_points: int) -> int:
        return 3

    @staticmethod
    def _area(x, y, n):
        return 0.5 * sum(x[i] * y[(i + 1) % n] - x[(i + 1) % n] * y[i] for i in range(n))

    def value(self, view: View, goal: View):
        ops = ops_for(view.x, view.y)
        n = view.n_points
        return ops.vector([sum(view.x[i] for i in range(n)) / n, sum(view.y[i] for i in range(n)) / n,
                           ops.log(self._area(view.x, view.y, n))])

    def interaction(self, view: View, goal: View):
        ops = ops_for(view.x, view.y, view.z)
        n = view.n_points
        x, y = view.x, view.y
        area = self._area(x, y, n)
        d_area = []  # d a / d (x_1, y_1, ..., x_n, y_n)
        for i in range(n):
            d_area += [0.5 * (y[(i + 1) % n] - y[(i - 1) % n]), 0.5 * (x[(i - 1) % n] - x[(i + 1) % n])]
        rows = [[1.0 / n if j % 2 == 0 else 0.0 for j in range(2 * n)],
                [1.0 / n if j % 2 == 1 else 0.0 for j in range(2 * n)],
                [d / area for d in d_area]]
        return ops.matrix(rows) @ point_interaction_matrix(x, y, view.z)


def approach_scenario(camera, **changes) -> mpcvs.Scenario:
    changes.setdefault("simulation", mpcvs.SimulationSettings(duration=8.0))
    return mpcvs.Scenario(name="approach", camera=camera, target_points=mpcvs.square_target(0.2),
                          initial_pose=mpcvs.pose([0.06, -0.04, 0.8]), desired_pose=mpcvs.pose([0, 0, 0.5]),
                          **changes)


def centroid_area_of(run: mpcvs.Run, camera: mpcvs.PinholeCamera, k: int) -> np.ndarray:
    m = camera.to_normalized(run.pixels[k])
    view = View(m[:, 0], m[:, 1], run.depths[k], np.eye(4))
    return CentroidArea().value(view, view)


# --------------------------------------------------------------------------- a feature set from outside

def test_a_user_feature_set_has_the_interaction_matrix_of_its_finite_differences(seed002_camera):
    feature = CentroidArea()
    cMo = mpcvs.pose([0.05, -0.03, 0.7], rpy_deg=[10, -8, 25])
    target = mpcvs.square_target(0.2)

    def features(pose):
        p = transform_points(pose, target)
        view = View(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2], pose)
        return feature.value(view, view), view

    s, view = features(cMo)
    numeric = np.zeros((3, 6))
    h = 1e-6
    for j in range(6):
        twist = np.zeros(6)
        twist[j] = h
        plus, _ = features(pose_inverse(se3_exp(twist)) @ cMo)   # the camera moves by the twist
        minus, _ = features(pose_inverse(se3_exp(-twist)) @ cMo)
        numeric[:, j] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(feature.interaction(view, view), numeric, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("controller", [
    lambda: mpcvs.IBVS(features=CentroidArea(), gain=1.0),
    # a task of rank 3: three twist directions are left to the regularization, made firmer than
    # its default (1e-6) so that IPOPT does not wander in them
    lambda: Nmpc(solver="ipopt", horizon=8, features=CentroidArea(), initial_guess="zero",
                 gain=2.0, weights=mpcvs.MpcWeights(linear=1e-3, angular=1e-3)),
], ids=["ibvs", "nmpc-ipopt"])
def test_a_classical_law_and_an_nmpc_servo_on_a_user_feature_set(seed002_camera, controller):
    scenario = approach_scenario(seed002_camera)
    run = mpcvs.simulate(scenario, controller())
    start = centroid_area_of(run, scenario.camera, 0)
    goal = centroid_area_of_desired(scenario)
    end = centroid_area_of(run, scenario.camera, -1)
    assert np.abs(start - goal).max() > 0.05
    assert np.abs(end - goal).max() < 1e-3 * np.abs(start - goal).max()
    assert run.meta["features"][0]["feature"] == "centroid-area"
    assert np.isfinite(run.twist).all() and (run.status[:-1] == "ok").all()


def centroid_area_of_desired(scenario: mpcvs.Scenario) -> np.ndarray:
    m = scenario.camera.to_normalized(scenario.desired_pixels())
    view = View(m[:, 0], m[:, 1], np.ones(scenario.n_points), np.eye(4))
    return CentroidArea().value(view, view)


def test_a_user_feature_set_and_controller_are_named_from_a_scenario_file_and_a_spec(seed002_camera):
    data = {"camera": {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.03, -0.02, 0.8]},
            "desired": {"translation": [0.0, 0.0, 0.5]}, "task": {"features": ["test_architecture:CentroidArea"]},
            "controllers": ["ibvs-current", "test_architecture:StopAndGo:speed=0.01"],
            "simulation": {"duration": 1.0}}
    scenario = scenario_from_dict(data)
    assert isinstance(scenario.features[0], CentroidArea)
    run = mpcvs.simulate(scenario, make_controller(scenario.controllers[0]))
    assert run.meta["features"][0]["class"] == "test_architecture:CentroidArea"
    custom = make_controller(scenario.controllers[1])
    assert isinstance(custom, StopAndGo) and custom.speed == 0.01
    run = mpcvs.simulate(scenario, custom)
    np.testing.assert_allclose(run.twist[:-1], np.tile([0, 0, 0.01, 0, 0, 0], (len(run) - 1, 1)))
    spec = make_controller("ibvs-mean:features=test_architecture:CentroidArea+points")
    assert [type(f).__name__ for f in spec.features.features] == ["CentroidArea", "ImagePoints"]
    with pytest.raises(ConfigurationError, match="no_such_module"):
        make_controller("no_such_module:Law")
    with pytest.raises(ScenarioError, match="task.features"):
        scenario_from_dict({**data, "task": {"features": ["test_architecture:NotThere"]}})


class StopAndGo(Controller):
    """A user controller: a constant forward speed along the optical axis."""

    def __init__(self, speed: float = 0.0, name: str = "stop-and-go"):
        self.speed, self.name = speed, name

    def reset(self, task: ServoTask) -> None:
        self.dimension = task.control.dimension

    def step(self, observation: Observation) -> Command:
        control = np.zeros(self.dimension)
        control[2] = self.speed
        return Command(control=control)


# --------------------------------------------------------------------------- OCP terms from outside

HEIGHT = -0.62  # the camera may not come closer to the target plane than this (world z)


def keep_away(ocp):
    ocp.add_constraint("keep_away", ocp["position"][2], stages="states", upper=HEIGHT)
    ocp.add_residual("vz", 0.1 * ocp["twist"][2], stages="controls")


@pytest.mark.parametrize("make", [lambda ext: Nmpc(solver="ipopt", horizon=8, extensions=ext),
                                  lambda ext: QpMpc(horizon=8, solver="daqp", extensions=ext)],
                         ids=["nmpc-ipopt", "qp-mpc-daqp"])
def test_a_constraint_added_from_outside_holds_at_every_step(seed002_camera, make):
    scenario = approach_scenario(seed002_camera, simulation=mpcvs.SimulationSettings(duration=4.0))
    free = mpcvs.simulate(scenario, make(()))
    kept = mpcvs.simulate(scenario, make([keep_away]))
    assert free.camera_positions[:, 2].max() > HEIGHT + 0.05  # without it the camera goes closer
    assert kept.camera_positions[:, 2].max() <= HEIGHT + 1e-6
    assert kept.camera_positions[:, 2].max() > HEIGHT - 0.01  # and the bound is reached
    assert kept.meta["settings"]["extensions"] == ["test_architecture:keep_away"]


# --------------------------------------------------------------------------- plants, noise, estimators

class Recorder(Controller):
    """Records the measured pixels; commands a constant twist."""

    def __init__(self, twist):
        self.twist, self.name, self.seen = np.asarray(twist, float), "recorder", []

    def reset(self, task: ServoTask) -> None:
        self.seen = []

    def step(self, observation: Observation) -> Command:
        self.seen.append((observation.pixels.copy(), observation.depths.copy()))
        return Command(control=self.twist)


def test_two_controllers_on_one_scenario_and_seed_see_the_same_pixel_noise(seed002_camera):
    scenario = approach_scenario(seed002_camera, noise=mpcvs.Noise(pixel_std=1.0, seed=4),
                                 simulation=mpcvs.SimulationSettings(duration=1.0))
    noise = []
    for twist in ([0, 0, 0.05, 0, 0, 0], [0.02, 0, 0, 0, 0, 0.3]):
        controller = Recorder(twist)
        run = mpcvs.simulate(scenario, controller)
        noise.append(np.array([seen - run.pixels[k] for k, (seen, _) in enumerate(controller.seen)]))
    assert np.abs(noise[0]).max() > 0.5
    np.testing.assert_array_equal(noise[0], noise[1])  # whatever the controllers did
    # switching on a depth error and a calibration error does not change the pixel draws
    other = scenario.with_changes(noise=mpcvs.Noise(pixel_std=1.0, depth_error=1e-12, focal_error=0.01, seed=4))
    controller = Recorder([0, 0, 0.05, 0, 0, 0])
    run = mpcvs.simulate(other, controller)
    np.testing.assert_array_equal(np.array([s - run.pixels[k] for k, (s, _) in enumerate(controller.seen)]), noise[0])
    # nor does the pixel noise change the depth factors
    depth_only = mpcvs.simulate(scenario.with_changes(noise=mpcvs.Noise(depth_error=0.2, seed=4)),
                                recorder := Recorder([0, 0, 0, 0, 0, 0]))
    with_pixels = mpcvs.simulate(scenario.with_changes(noise=mpcvs.Noise(depth_error=0.2, pixel_std=2.0, seed=4)),
                                 recorder2 := Recorder([0, 0, 0, 0, 0, 0]))
    np.testing.assert_array_equal(recorder.seen[0][1], recorder2.seen[0][1])
    assert depth_only.meta["estimation"]["factors"] == with_pixels.meta["estimation"]["factors"]


def test_pbvs_from_pnp_degrades_with_pixel_noise_and_calibration_error_an_oracle_does_not(seed002_camera):
    clean = mpcvs.load_scenario(_problems() / "square-general.toml")
    noisy = clean.with_changes(noise=mpcvs.Noise(pixel_std=3.0, focal_error=0.2, seed=1))
    runs = {label: mpcvs.simulate(sc, mpcvs.PBVS(), duration=1.0)
            for label, sc in (("clean", clean), ("noisy", noisy),
                              ("oracle", noisy.with_changes(estimation=mpcvs.Estimation(pose="oracle"))))}
    assert runs["clean"].meta["estimation"]["pose"] == "pnp" and runs["oracle"].meta["estimation"]["oracle"]
    first = {label: run.twist[0] for label, run in runs.items()}
    assert np.abs(first["noisy"] - first["clean"]).max() > 0.01  # the noise reaches PBVS through PnP
    np.testing.assert_allclose(first["oracle"], first["clean"], rtol=0, atol=1e-12)  # an oracle ignores it


def _problems():
    from pathlib import Path

    return Path(__file__).resolve().parent.parent / "problems"


@pytest.mark.parametrize("depth, expected", [("desired", "desired"), (0.7, 0.7)])
def test_depth_estimators(seed002_camera, depth, expected):
    scenario = approach_scenario(seed002_camera, estimation=mpcvs.Estimation(depth=depth),
                                 simulation=mpcvs.SimulationSettings(duration=0.2))
    controller = Recorder([0, 0, 0.05, 0, 0, 0])
    mpcvs.simulate(scenario, controller)
    wanted = transform_points(scenario.desired_pose, scenario.target_points)[:, 2] if expected == "desired" \
        else np.full(4, expected)
    for _, depths in controller.seen:
        np.testing.assert_array_equal(depths, wanted)


def test_a_moving_target_is_seen_moving(seed002_camera):
    twist = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.1])
    scenario = approach_scenario(seed002_camera, target_twist=twist, simulation=mpcvs.SimulationSettings(duration=1.0))
    run = mpcvs.simulate(scenario, Recorder(np.zeros(6)))
    for k in (5, 20):
        wMo = se3_exp(twist * run.time[k])
        expected = scenario.camera.project(transform_points(scenario.initial_pose @ wMo, scenario.target_points))
        np.testing.assert_allclose(run.pixels[k], expected, rtol=0, atol=1e-9)


def test_the_plant_saturates_a_command_like_a_drive():
    control = mpcvs.ControlSpace("camera twist", ("vx", "vy", "vz", "wx", "wy", "wz"),
                                 np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0]), np.array([0.05] * 3 + [np.inf] * 3))
    applied, saturated = control.saturate(np.array([0.4, 0.0, 0.2, 0.0, 0.0, 1.0]), np.zeros(6))
    assert saturated
    np.testing.assert_allclose(applied, [0.05, 0.0, 0.025, 0.0, 0.0, 0.125])  # direction kept
    applied, saturated = control.saturate(np.array([0.01, 0, 0, 0, 0, 0.1]), np.zeros(6))
    assert not saturated and applied[0] == 0.01


# --------------------------------------------------------------------------- settings and keys

@pytest.mark.parametrize("make, field", [
    (lambda: mpcvs.SimulationSettings(dt=-0.05), "simulation.dt"),
    (lambda: mpcvs.SimulationSettings(dt=0.0), "simulation.dt"),
    (lambda: mpcvs.SimulationSettings(duration=-1.0), "simulation.duration"),
    (lambda: mpcvs.SimulationSettings(duration=1e9, dt=1e-3), "simulation.duration"),
    (lambda: mpcvs.SimulationSettings(tolerance_px=float("nan")), "simulation.tolerance_px"),
    (lambda: mpcvs.SimulationSettings(dt=True), "simulation.dt"),
    (lambda: mpcvs.Noise(pixel_std=-1.0), "noise.pixel_std"),
    (lambda: mpcvs.Noise(pixel_std=float("nan")), "noise.pixel_std"),
    (lambda: mpcvs.Noise(seed=-1), "noise.seed"),
    (lambda: mpcvs.Noise(seed=1.5), "noise.seed"),
    (lambda: mpcvs.Estimation(depth="sonar"), "estimation.depth"),
    (lambda: mpcvs.Estimation(depth=-2.0), "estimation.depth"),
    (lambda: mpcvs.Estimation(pose="gps"), "estimation.pose"),
    (lambda: mpcvs.IBVS(features="no-such-feature"), "feature"),
    (lambda: mpcvs.IBVS(rcond=2.0), "rcond"),
    (lambda: mpcvs.IBVS(backend="gpu"), "backend"),
    (lambda: mpcvs.IBVS(max_linear="fast"), "max_linear"),
    (lambda: mpcvs.IBVS(max_angular=True), "max_angular"),
    (lambda: mpcvs.PBVS(smooth_start=True), "smooth_start"),
    (lambda: mpcvs.Constraints(soft="fov"), "soft"),
    (lambda: mpcvs.PoseFeatures("cMc"), "variant"),
    (lambda: mpcvs.ImagePoints(weight=0.0), "weight"),
    (lambda: mpcvs.ImagePoints(selection=(0, 0)), "selection"),
])
def test_bad_settings_fail_before_work_starts_naming_the_field(make, field):
    with pytest.raises(ConfigurationError, match=field.replace(".", r"\.")):
        make()


@pytest.mark.parametrize("key, value", [("margin_px", -1.0), ("margin_px", True), ("z_min", 0.0), ("terminal", 1),
                                        ("max_linear", "fast"), ("max_angular", [0.1, 0.2]), ("max_linear_change", 0.0),
                                        ("soft", ["fvo"]), ("joint_margin", float("inf"))])
def test_a_constraint_is_checked_once_the_scenario_file_naming_its_field(key, value):
    """The loader reads the [constraints] table and lets Constraints check it: the same reason,
    the field qualified by the table."""
    with pytest.raises(ConfigurationError) as direct:
        mpcvs.Constraints(**{key: tuple(value) if isinstance(value, list) else value})
    data = {"camera": {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.03, -0.02, 0.8]},
            "desired": {"translation": [0.0, 0.0, 0.5]}, "constraints": {key: value}}
    with pytest.raises(ScenarioError) as from_file:
        scenario_from_dict(data, source="s.toml")
    assert from_file.value.field == f"constraints.{key}" and from_file.value.value == value
    assert str(direct.value).split(": ", 1)[1] == from_file.value.reason
    with pytest.raises(ScenarioError, match=r"known here: joint_margin, margin_px, .*z_min"):
        scenario_from_dict({**data, "constraints": {"marginpx": 1.0}})


def test_compiled_functions_are_cached_by_everything_their_builder_reads(seed002_camera):
    task = approach_scenario(seed002_camera).servo_task(seed002_camera)
    functions = {}
    for interaction in ("current", "desired", "mean"):
        for features in (None, CentroidArea(), mpcvs.ImagePoints(selection=(0, 1, 2))):
            law = mpcvs.IBVS(interaction=interaction, features=features, backend="casadi")
            law.reset(task)
            functions[(interaction, type(features).__name__, getattr(features, "selection", None))] = law._function.function
    assert len({id(f) for f in functions.values()}) == 9  # no two structures share a Function
    again = mpcvs.IBVS(interaction="mean", features=CentroidArea(), backend="casadi")
    again.reset(task)
    assert again._function.function is functions[("mean", "CentroidArea", None)]  # built once
    assert fingerprint(mpcvs.ImagePoints(weight=2.0)) != fingerprint(mpcvs.ImagePoints(weight=3.0))


# --------------------------------------------------------------------------- run fields

def test_every_field_a_run_records_is_a_declared_attribute():
    from mpcvs.sim.run import Run, _Column, _fields
    from mpcvs.world.mujoco_plant import MujocoPlant

    names = set(_fields(4, 6, 7)) | set(MujocoPlant.PHYSICS_FIELDS)
    declared = {name for name, value in vars(Run).items() if isinstance(value, _Column)}
    assert names == declared
    run = Run.allocate(3, 4, {}, n_controls=6)
    run.arrays["time"][:] = [0.0, 0.05, 0.1]
    assert run.time is run.arrays["time"] and run.time[2] == 0.1
    with pytest.raises(AttributeError, match="no field 'joints'"):
        run.joints  # a free camera has none
    assert not hasattr(run, "joint_torque") and not hasattr(run, "no_such_field")


# --------------------------------------------------------------------------- import graph

def _import_graph() -> dict[str, set[str]]:
    """Module -> the mpcvs modules it imports, anywhere in its body (a function-level import is
    an import too), except under ``if TYPE_CHECKING:`` (annotations, not run)."""
    import ast
    from pathlib import Path

    root = Path(mpcvs.__file__).parent

    def name_of(path: Path) -> str:
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    modules = {name_of(p): p for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text())
        skipped = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and "TYPE_CHECKING" in ast.unparse(node.test) for n in ast.walk(node)}
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        deps: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else [])) if node.level else node.module or ""
                found = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules]
                deps.update(found or ([target] if target in modules else []))
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name in modules)
        graph[module] = deps - {module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_within_mpcvs():
    graph = _import_graph()
    assert {"mpcvs.cli", "mpcvs.cli_campaigns", "mpcvs.sim.run", "mpcvs.sim.metrics", "mpcvs.servo"} <= set(graph)
    assert "mpcvs.cli_common" in graph["mpcvs.cli_campaigns"]  # the graph sees function-level imports
    assert _cycles(graph) == []


#: The layers of mpcvs, lowest first: a module imports only modules of its own layer or lower ones.
#: A module belongs to the layer of the longest name here that is it or a package containing it
#: (:func:`_layer_of`); a new module without a layer fails the test.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("kernels", ("mpcvs._version", "mpcvs.errors", "mpcvs.validation", "mpcvs.names", "mpcvs.backend",
                 "mpcvs.compiled", "mpcvs.geometry", "mpcvs.camera", "mpcvs.constraints", "mpcvs.measurement")),
    ("models and the simulated world", ("mpcvs.features", "mpcvs.vision", "mpcvs.robots", "mpcvs.rigs",
                                        "mpcvs.world")),
    ("controllers and estimators", ("mpcvs.controller", "mpcvs.laws", "mpcvs.mpc", "mpcvs.estimation")),
    ("the online loop and lookup by name", ("mpcvs.servo", "mpcvs.registry")),
    ("scenarios, the simulated loop, runs and metrics", ("mpcvs.sim",)),
    ("analysis", ("mpcvs.analysis",)),
    ("the command line and the package", ("mpcvs.cli", "mpcvs.cli_common", "mpcvs.cli_campaigns", "mpcvs.__main__",
                                          "mpcvs")),
)


def _layer_of(module: str, layers=LAYERS) -> int | None:
    """The index in ``layers`` of the longest name that is ``module`` or a package containing it
    (a top-level name, the package ``mpcvs`` itself, only for itself); ``None`` if there is none."""
    best, found = -1, None
    for index, (_, names) in enumerate(layers):
        for name in names:
            inside = module == name or ("." in name and module.startswith(name + "."))
            if inside and len(name) > best:
                best, found = len(name), index
    return found


def _layer_violations(graph: dict[str, set[str]], layers=LAYERS) -> list[str]:
    """``"a (layer) imports b (higher layer)"`` for every import from a lower layer into a higher one."""
    out = []
    for module in sorted(graph):
        low = _layer_of(module, layers)
        for imported in sorted(graph[module]):
            high = _layer_of(imported, layers)
            if low is not None and high is not None and high > low:
                out.append(f"{module} ({layers[low][0]}) imports {imported} ({layers[high][0]})")
    return out


def test_the_layer_check_finds_an_upward_import():
    layers = (("low", ("p.a",)), ("high", ("p.b", "p")))
    graph = {"p.a.x": {"p.b.y"}, "p.b.y": {"p.a.x"}, "p": {"p.a"}, "p.a": set()}
    assert _layer_violations(graph, layers) == ["p.a.x (low) imports p.b.y (high)"]
    assert _layer_of("p.c", layers) is None and _layer_of("p", layers) == 1 and _layer_of("p.bb", layers) is None


def test_every_module_has_a_layer_and_none_imports_a_higher_one():
    graph = _import_graph()
    assert [m for m in sorted(graph) if _layer_of(m) is None] == []
    assert "mpcvs.rigs.base" in graph["mpcvs.world.plant"]  # the world stands on the rigs
    assert _layer_of("mpcvs.world.plant") < _layer_of("mpcvs.laws.ibvs") < _layer_of("mpcvs.servo") \
        < _layer_of("mpcvs.sim.harness") < _layer_of("mpcvs.analysis.sweep") < _layer_of("mpcvs.cli")
    assert _layer_violations(graph) == []
