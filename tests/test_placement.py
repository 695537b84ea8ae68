"""A new target placement is a new number, not a new build (issue 19 item 3): the rig's structure
(:meth:`mpcvs.rigs.base.Rig.structure`) reproduces the rig where the compiled functions read it,
the compiled functions are keyed by it, and runs of two placements through one controller equal
runs of each placement through a fresh build."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import mpcvs
import mpcvs.compiled
import mpcvs.mpc.base
from mpcvs.geometry import homogeneous, pose_inverse, rotation_from_rpy
from mpcvs.registry import make_controller
from mpcvs.rigs import EyeInHand, EyeToHand, FreeCamera, MobileBasePan, Rig
from mpcvs.rigs.free import pose_state
from mpcvs.robots import panda, ur5
from mpcvs.world.plant import Plant, rig_view_function

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
CMO = homogeneous(rotation_from_rpy(0.1, -0.2, 0.3), np.array([0.05, -0.02, 1.0]))
Q_PANDA = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
Q_UR5 = np.array([0.2, -1.2, 1.4, -1.7, -1.5, 0.3])


def _rigs() -> dict[str, tuple[Rig, np.ndarray]]:
    return {
        "free": (FreeCamera(homogeneous(rotation_from_rpy(0.3, 0.1, -0.2), np.array([0.4, -0.1, 0.2]))),
                 pose_state(pose_inverse(CMO))),
        "eye-in-hand": (EyeInHand.placed(panda(), "eye-in-hand", np.eye(4), Q_PANDA, CMO), Q_PANDA),
        "eye-to-hand": (EyeToHand.placed(ur5(), "eye-to-hand", homogeneous(np.eye(3), np.array([0.5, 0, 1.5])),
                                         Q_UR5, CMO), Q_UR5),
        "mobile-base": (MobileBasePan.placed([0.3, -0.2, 0.4, 0.2], CMO), np.array([0.3, -0.2, 0.4, 0.2])),
    }


def _numbers(value: object) -> np.ndarray:
    return np.array(ca.DM(value) if isinstance(value, (ca.SX, ca.MX, ca.DM)) else value, dtype=float)


@pytest.mark.parametrize("name", sorted(_rigs()))
def test_structure_reproduces_the_rig(name: str) -> None:
    """At random states, the structural rig gives the same camera pose, Jacobian, step, predicted
    points and position as the rig, and its target pose times the placement is the rig's."""
    rig, x0 = _rigs()[name]
    structure, placement = rig.structure()
    assert structure is not rig and not np.allclose(placement, np.eye(4))
    assert np.allclose(structure.target_pose(x0), np.eye(4)) or name == "eye-to-hand"
    rng = np.random.default_rng(7)
    points = rng.uniform(-0.2, 0.2, (3, 4)) + np.array([[0.0], [0.0], [1.0]])
    u = rng.uniform(-0.1, 0.1, rig.control_space(mpcvs.Constraints(), 1.0).dimension)
    for _ in range(5):
        x = x0 + rng.uniform(-0.05, 0.05, x0.size)
        start, reference = (_numbers(v).reshape(-1) for v in rig.model_start(rig.camera_pose(x0), x0))
        assert np.allclose(_numbers(structure.target_pose(x)) @ placement, _numbers(rig.target_pose(x)), atol=1e-12)
        for method, args in (("camera_pose", (x,)), ("camera_jacobian", (x,)), ("step", (x, u, 0.05)),
                             ("model_points", (start, reference, points)),
                             ("model_position", (start, reference)),
                             ("workspace_point", (x,))):
            ours, theirs = getattr(structure, method)(*args), getattr(rig, method)(*args)
            np.testing.assert_allclose(_numbers(ours), _numbers(theirs), atol=1e-12, err_msg=method)


@pytest.mark.parametrize("name", sorted(_rigs()))
def test_plant_of_the_structure_equals_the_rigs_own_view(name: str) -> None:
    """The plant (compiled from the structure) against rig_view_function of the rig itself."""
    rig, x0 = _rigs()[name]
    plant = Plant(rig, x0, rig.control_space(mpcvs.Constraints(), 0.05))
    own = rig_view_function(rig)
    out = own(x=x0)
    np.testing.assert_allclose(plant.camera_pose(), _numbers(out["wMc"]), atol=1e-12)
    np.testing.assert_allclose(plant.camera_jacobian(), _numbers(out["J"]), atol=1e-12)
    wMo = _numbers(out["wMo"]) if "wMo" in out else _numbers(rig.target_pose(x0))
    np.testing.assert_allclose(plant.target_pose(), wMo, atol=1e-12)


def _placed(sc: mpcvs.Scenario, shift: np.ndarray) -> mpcvs.Scenario:
    rig = sc.rig
    mount = rig.target_mount.copy()
    mount[:3, 3] += shift
    moved = type(rig)(rig.arm, rig.camera_mount, mount)
    return sc.with_changes(rig=moved, initial_pose=np.asarray(moved.camera_target(sc.initial_state), dtype=float))


def _clear_in_process_caches() -> None:
    mpcvs.compiled._BUILT.clear()
    mpcvs.mpc.base._PROBLEMS.clear()


@pytest.mark.parametrize("problem, spec, shifts", [
    ("panda-eye-in-hand-joint-limit", "qp-mpc-joint", ([0.0, 0.0, 0.0], [0.02, -0.01, 0.01])),
    ("ur5-eye-to-hand", "joint-current", ([0.0, 0.0, 0.0], [0.0, 0.01, -0.01])),
])
def test_two_placements_through_one_build_equal_fresh_builds(problem: str, spec: str, shifts: tuple) -> None:
    """Placement A then B through one controller: no build for B (the compiled store is not
    grown), and B's run equals B's run through a fresh build (in-process caches cleared) to
    1e-9; A and B differ (the placement does act)."""
    base = mpcvs.load_scenario(PROBLEMS / f"{problem}.toml")
    a, b = (_placed(base, np.array(s)) for s in shifts)
    duration = 6 * base.simulation.dt
    controller = make_controller(spec)
    run_a = mpcvs.simulate(a, controller, duration=duration)
    built = len(mpcvs.compiled._BUILT)
    run_b = mpcvs.simulate(b, controller, duration=duration)
    assert len(mpcvs.compiled._BUILT) == built  # nothing new built for the new placement
    _clear_in_process_caches()
    fresh = mpcvs.simulate(b, make_controller(spec), duration=duration)
    assert len(run_b) == len(fresh) > 1
    for field in ("control", "twist", "pixels", "wMc", "joints"):
        np.testing.assert_allclose(run_b.arrays[field], fresh.arrays[field], rtol=0, atol=1e-9, err_msg=field)
    assert not np.allclose(run_a.arrays["pixels"][:len(run_b)], run_b.arrays["pixels"][:len(run_a)])


def test_list_cache_prints_the_key(capsys: pytest.CaptureFixture[str]) -> None:
    """``mpcvs list --cache``: the folder and the code key every stored Function's key includes."""
    from mpcvs.cli import main

    assert main(["list", "--cache"]) == 0
    out = capsys.readouterr().out
    assert mpcvs.compiled._code_digest()[:24] in out and str(mpcvs.compiled.cache_dir()) in out
