"""A new camera mounting is a new number, not a new build (issue 19 item 3): the arm's predictive
problem takes the hand-eye pose (``eMc``, or ``bMc`` eye-to-hand) as a task parameter
(:meth:`mpcvs.rigs.base.Rig.with_mount`, :attr:`mpcvs.mpc.symbols.ModelSymbols.camera_mount`).
The rig of a symbolic mounting evaluated at a mounting equals the rig built with it; a controller
reset on a new mounting builds nothing and takes under 50 ms; its run equals the run of a fresh
build to 1e-9; and the mounting does act (two mountings, two runs)."""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import mpcvs
import mpcvs.compiled
import mpcvs.mpc.base
from mpcvs.geometry import homogeneous, rotation_from_rpy
from mpcvs.registry import make_controller
from mpcvs.rigs import EyeInHand, EyeToHand, FreeCamera
from mpcvs.robots import panda, ur5

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
CMO = homogeneous(rotation_from_rpy(0.1, -0.2, 0.3), np.array([0.05, -0.02, 1.0]))
Q_PANDA = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
Q_UR5 = np.array([0.2, -1.2, 1.4, -1.7, -1.5, 0.3])
#: A second hand-eye pose: 2 cm and a few degrees off the shipped one.
NUDGE = homogeneous(rotation_from_rpy(0.03, -0.05, 0.08), np.array([0.01, -0.02, 0.015]))


def _rigs() -> dict[str, tuple[object, np.ndarray]]:
    return {"eye-in-hand": (EyeInHand.placed(panda(), "eye-in-hand", NUDGE, Q_PANDA, CMO), Q_PANDA),
            "eye-to-hand": (EyeToHand.placed(ur5(), "eye-to-hand",
                                             homogeneous(rotation_from_rpy(3.0, 0.1, 0.0), np.array([0.5, 0, 1.5])),
                                             Q_UR5, CMO), Q_UR5)}


@pytest.mark.parametrize("name", sorted(_rigs()))
def test_a_symbolic_mounting_reproduces_the_rig(name: str) -> None:
    """At random states, the rig at a symbolic mounting, evaluated at the rig's mounting, gives the
    rig's camera pose, Jacobian, predicted points and position (1e-12); at the identity mounting
    it does not (the mounting acts)."""
    rig, x0 = _rigs()[name]
    mount = ca.SX.sym("mount", 4, 4)
    x, reference = ca.SX.sym("x", x0.size), ca.SX.sym("reference", x0.size)
    points = ca.SX.sym("points", 3, 4)
    symbolic = rig.with_mount(mount)
    at_identity = rig.with_mount(np.eye(4))
    assert symbolic is not rig and np.array_equal(rig.mount(), getattr(rig, rig.mount_field))
    rng = np.random.default_rng(3)
    measured = rng.uniform(-0.2, 0.2, (3, 4)) + np.array([[0.0], [0.0], [1.0]])
    for method, args, numbers in (("camera_pose", (x,), ()), ("camera_jacobian", (x,), ()),
                                  ("model_points", (x, reference, points), (measured,)),
                                  ("model_position", (x, reference), ())):
        f = ca.Function(method, [mount, x, reference, points], [ca.SX(getattr(symbolic, method)(*args))])
        for _ in range(3):
            xk = x0 + rng.uniform(-0.1, 0.1, x0.size)
            numeric = (xk, x0, *numbers)[:len(args)]
            ours = np.array(f(rig.mount(), xk, x0, measured if numbers else np.zeros((3, 4))), dtype=float)
            theirs = np.array(ca.DM(getattr(rig, method)(*numeric)) if method != "camera_jacobian"
                              else getattr(rig, method)(*numeric), dtype=float)
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12, err_msg=method)
            identity = np.array(ca.DM(at_identity.camera_pose(xk)), dtype=float)
            assert not np.allclose(identity, np.array(rig.camera_pose(xk), dtype=float), atol=1e-3)


def test_rigs_without_a_mounting_are_their_own() -> None:
    """A rig without :attr:`mount_field`: ``with_mount`` is the rig itself, ``mount`` the identity."""
    rig = FreeCamera()
    assert rig.with_mount(ca.SX.sym("m", 4, 4)) is rig and np.array_equal(rig.mount(), np.eye(4))


class BakedEyeInHand(EyeInHand):
    """The eye-in-hand rig with its mounting compiled in (no :attr:`mount_field`): an independent
    build for each mounting, to compare the parametric problem with."""

    mount_field = None


def _mounted(sc: mpcvs.Scenario, nudge: np.ndarray, kind: type = EyeInHand) -> mpcvs.Scenario:
    """The scenario with its hand-eye pose moved by ``nudge`` (the target where it was, so the
    initial view changes with the mounting; the goal image is the same), on a rig of ``kind``."""
    rig = sc.rig
    moved = kind(rig.arm, rig.camera_mount @ nudge, rig.target_mount)
    return sc.with_changes(rig=moved, initial_pose=np.asarray(moved.camera_target(sc.initial_state), dtype=float))


def _clear_in_process_caches() -> None:
    mpcvs.compiled._BUILT.clear()
    mpcvs.mpc.base._PROBLEMS.clear()


@pytest.mark.parametrize("spec", ["qp-mpc-joint:solver=osqp", "nmpc-joint-rti"])
def test_a_new_mounting_builds_nothing_and_equals_a_fresh_build(spec: str) -> None:
    """Mounting A then B through one controller: the reset on B builds nothing and takes under
    50 ms; B's run equals B's run through a fresh build with B's mounting compiled in
    (:class:`BakedEyeInHand`, in-process caches cleared, CasADi's virtual machine) to 1e-9; A's
    and B's runs differ."""
    base = mpcvs.load_scenario(PROBLEMS / "panda-eye-in-hand-joint-limit.toml")
    a, b = base, _mounted(base, NUDGE)
    duration = 6 * base.simulation.dt
    controller = make_controller(spec)
    run_a = mpcvs.simulate(a, controller, duration=duration)
    task_b = b.servo_task(b.camera)
    built = len(mpcvs.compiled._BUILT)
    start = time.perf_counter()
    controller.reset(task_b)
    setup = time.perf_counter() - start
    assert len(mpcvs.compiled._BUILT) == built  # nothing new built for the new mounting
    assert setup < 0.05, f"reset on a new mounting took {setup * 1e3:.1f} ms"
    run_b = mpcvs.simulate(b, controller, duration=duration)
    _clear_in_process_caches()
    baked = _mounted(base, NUDGE, BakedEyeInHand)
    assert np.array_equal(baked.rig.mount(), np.eye(4))  # B's mounting is in its structure
    # evaluated by CasADi's virtual machine: no C to compile for the baked structure
    fresh = mpcvs.simulate(baked, make_controller(spec + ("," if ":" in spec else ":") + "backend=casadi"),
                           duration=duration)
    assert len(run_b) == len(fresh) > 1
    for field in ("control", "twist", "pixels", "wMc", "joints"):
        np.testing.assert_allclose(run_b.arrays[field], fresh.arrays[field], rtol=0, atol=1e-9, err_msg=field)
    assert not np.allclose(run_a.arrays["control"][1:], run_b.arrays["control"][1:], atol=1e-6)
