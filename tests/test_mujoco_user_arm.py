"""A user's own MJCF in the MuJoCo world, named by its joints, its flange (and optionally its camera
and target): the shipped Panda with every name changed, loaded from a scenario table, and a small
3-joint arm written here with its mpcvs model; both servoed from MuJoCo's frames.

MuJoCo Menagerie is not on this machine (its pip package downloads the models at run time, and
there is no internet): the MJCF files are written by the tests.

Skipped only when ``import mujoco`` fails; rendering runs headless (EGL, no display)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mpcvs.errors import ConfigurationError
from mpcvs.world.mujoco_scene import import_mujoco

try:
    mujoco = import_mujoco()  # sets MUJOCO_GL=egl first when there is no display
except ConfigurationError:  # pragma: no cover - the mujoco extra is not installed
    pytest.skip("mujoco is not installed", allow_module_level=True)

import mpcvs  # noqa: E402
from mpcvs.registry import make_controller  # noqa: E402
from mpcvs.rigs import MountedArm  # noqa: E402
from mpcvs.robots import Joint, JointLimits, SerialArm  # noqa: E402
from mpcvs.sim.loader import scenario_from_dict  # noqa: E402
from mpcvs.sim.scenario import Scenario  # noqa: E402
from mpcvs.sim.settings import SimulationSettings  # noqa: E402
from mpcvs.world.image_sensor import SensorSettings  # noqa: E402
from mpcvs.world.mujoco_plant import MujocoPlant, MujocoSettings  # noqa: E402
from mpcvs.world.mujoco_scene import PANDA_MJCF, MjcfArm  # noqa: E402
from mpcvs.world.timing import CameraTiming  # noqa: E402

FRAMES = {"kind": "image", "renderer": "mujoco", "frame_rate": 20.0}
CAMERA = mpcvs.PinholeCamera(fx=320.0, fy=320.0, u0=160.0, v0=120.0, width=320, height=240)
Q0_PANDA = [0.0, 0.3, 0.0, -1.4, 0.0, 1.7, 0.785]
LAW = "joint-current:gain=2"  # the joint-space law at twice its default gain: short runs


def _renamed_panda(tmp_path) -> tuple[str, list[str]]:
    """The shipped Panda MJCF with every name (bodies, joints, geoms, sites, the model) changed."""
    text = re.sub("panda", "arm7", PANDA_MJCF.read_text(), flags=re.IGNORECASE)
    text = text.replace('"flange"', '"tool0"')
    assert "panda" not in text.lower()
    path = tmp_path / "arm7.xml"
    path.write_text(text)
    return str(path), [f"arm7_joint{i}" for i in range(1, 8)]


def test_the_renamed_panda_from_a_scenario_table(tmp_path):
    """``[robot.mujoco] mjcf, joints, flange`` name the user's MJCF: MuJoCo's camera and target
    are the rig's at random joints (1e-9), and the arm converges from its rendered frames."""
    path, joints = _renamed_panda(tmp_path)
    q0 = np.array(Q0_PANDA)
    data = {"camera": {"fx": 320.0, "fy": 320.0, "u0": 159.5, "v0": 119.5, "width": 320, "height": 240},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.0, 0.0, 0.5]},
            "robot": {"model": "panda", "mounting": "eye-in-hand", "initial_joints": Q0_PANDA,
                      "desired_joints": (q0 + [0.04, 0.01, 0, 0.03, 0, 0.0, 0.3]).tolist(),
                      "camera": {"translation": [0.05, 0.0, 0.0]}, "plant": "mujoco",
                      "mujoco": {"mjcf": path, "joints": joints, "flange": "arm7_link8"}},
            "sensor": FRAMES, "simulation": {"dt": 0.05, "duration": 10.0, "tolerance_px": 0.5}}
    scenario = scenario_from_dict(data)
    assert scenario.physics.arm == MjcfArm(path=Path(path), joints=tuple(joints), flange="arm7_link8")
    plant = scenario.plant()
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = scenario.rig.arm.random_configuration(rng)
        plant.place(q)
        bMc, bMo = scenario.rig.poses(q)
        assert np.abs(plant.camera_pose() - bMc).max() < 1e-9
        assert np.abs(plant.target_pose() - bMo).max() < 1e-9
    run = mpcvs.simulate(scenario, make_controller(LAW))
    assert run.meta["outcome"] == "converged"
    assert run.meta["plant"]["mjcf"] == path and run.meta["plant"]["joints"] == joints
    data["robot"]["mujoco"]["flange"] = "panda_link8"
    with pytest.raises(ConfigurationError, match="robot.mujoco.flange"):
        scenario_from_dict(data).plant()


# --------------------------------------------------------------------------- a 3-joint arm

def _translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


#: A shoulder yaw, a shoulder pitch and an elbow pitch; links of 0.4 and 0.3 m; the tool frame at
#: the forearm's end, its x along the forearm.
THREE_R = SerialArm(
    "three-r",
    [Joint("revolute", axis=[0.0, 0.0, 1.0], pre=_translation(0.0, 0.0, 0.2), name="yaw"),
     Joint("revolute", axis=[0.0, 1.0, 0.0], pre=_translation(0.0, 0.0, 0.1), name="pitch"),
     Joint("revolute", axis=[0.0, 1.0, 0.0], pre=_translation(0.4, 0.0, 0.0), name="elbow")],
    JointLimits.create(3, lower=-2.5, upper=2.5, velocity=2.0, acceleration=10.0, effort=40.0),
    source="tests/test_mujoco_user_arm.py", tool=_translation(0.3, 0.0, 0.0))

THREE_R_MJCF = """<mujoco model="three-r">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <worldbody>
    <body name="shoulder" pos="0 0 0.2">
      <joint name="yaw" axis="0 0 1" range="-2.5 2.5" actuatorfrcrange="-40 40" armature="0.02"/>
      <geom type="cylinder" size="0.05 0.05" mass="2"/>
      <body name="upper_arm" pos="0 0 0.1">
        <joint name="pitch" axis="0 1 0" range="-2.5 2.5" actuatorfrcrange="-40 40" armature="0.02"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1.5"/>
        <body name="forearm" pos="0.4 0 0">
          <joint name="elbow" axis="0 1 0" range="-2.5 2.5" actuatorfrcrange="-40 40" armature="0.02"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" mass="1"/>
          <body name="wrist" pos="0.3 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

#: The camera on the tool, looking along the forearm (camera z = tool x, camera x = tool y).
CAMERA_MOUNT = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
Q0 = np.array([0.0, -0.3, 1.6])


def _three_r_scenario(tmp_path, gains: float = 1.0) -> Scenario:
    path = tmp_path / "three_r.xml"
    path.write_text(THREE_R_MJCF)
    rig = MountedArm.placed(THREE_R, "eye-in-hand", CAMERA_MOUNT, Q0, mpcvs.pose([0.0, 0.0, 0.4]))
    physics = MujocoSettings(arm=MjcfArm(path=path, joints=("yaw", "pitch", "elbow"), flange="wrist"),
                             kp=tuple(gains * np.array([300.0, 300.0, 100.0])),
                             kv=tuple(gains ** 0.5 * np.array([20.0, 20.0, 8.0])))
    sensor = SensorSettings(kind="image", renderer="mujoco", timing=CameraTiming(frame_rate=20.0))
    qd = Q0 + [0.08, 0.04, -0.06]
    return Scenario(name="three-r", camera=CAMERA, target_points=mpcvs.square_target(0.15),
                    initial_pose=rig.camera_target(Q0), desired_pose=rig.camera_target(qd), rig=rig,
                    initial_state=Q0, physics=physics, sensor=sensor, controllers=("joint-current",),
                    simulation=SimulationSettings(dt=0.05, duration=5.0, tolerance_px=0.5))


def test_a_three_joint_arm_of_the_users_mjcf(tmp_path):
    """The 3-joint arm's MJCF (its own joint and body names, mpcvs adding the camera and the target):
    MuJoCo's kinematics equal the mpcvs model at random joints to 1e-9; the joint-space law
    servoes it from its MuJoCo frames to 0.5 px with gravity compensated, and its stiff run follows
    the kinematic plant's within 1 px."""
    scenario = _three_r_scenario(tmp_path)
    plant = scenario.plant()
    assert isinstance(plant, MujocoPlant) and plant.scene.ranges.tolist() == [[-2.5, 2.5]] * 3
    rng = np.random.default_rng(12)
    for _ in range(20):
        q = THREE_R.random_configuration(rng)
        plant.place(q)
        bMc, bMo = scenario.rig.poses(q)
        assert np.abs(plant.camera_pose() - bMc).max() < 1e-9
        assert np.abs(plant.target_pose() - bMo).max() < 1e-9
    run = mpcvs.simulate(scenario, make_controller(LAW))
    assert run.meta["outcome"] == "converged"
    assert np.abs(run.measured - run.pixels).max() < 0.3
    stiff = _three_r_scenario(tmp_path, gains=100.0).with_changes(sensor=SensorSettings())
    kinematic = mpcvs.simulate(stiff.with_changes(physics=None), make_controller(LAW))
    physics = mpcvs.simulate(stiff, make_controller(LAW))
    assert kinematic.meta["outcome"] == physics.meta["outcome"] == "converged"
    n = min(len(kinematic), len(physics))
    assert np.abs(physics.pixels[:n] - kinematic.pixels[:n]).max() < 1.0


def test_a_users_mjcf_that_is_not_the_rigs_arm_is_refused(tmp_path):
    """The forearm 1 cm longer in the MJCF than in the model: refused at the start, by name."""
    scenario = _three_r_scenario(tmp_path)
    path = tmp_path / "longer.xml"
    path.write_text(THREE_R_MJCF.replace('<body name="wrist" pos="0.3 0 0"/>', '<body name="wrist" pos="0.31 0 0"/>'))
    longer = scenario.with_changes(physics=MujocoSettings(arm=MjcfArm(path=path, joints=("yaw", "pitch", "elbow"),
                                                                      flange="wrist"), kp=(1.0,) * 3, kv=(1.0,) * 3))
    with pytest.raises(ConfigurationError, match="robot.mujoco.camera"):
        longer.plant()
