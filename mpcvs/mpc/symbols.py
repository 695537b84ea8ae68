r"""The symbols a predictive model is written in, and the numbers packed into them each step.

:class:`ModelSymbols` holds the task parameters (desired pixels and depths, the controller's
intrinsics, :math:`\Delta t`, the target points, the goal pose, the camera's mounting on the rig)
and the observation (pixels, depth estimates, point estimates, pose estimate, camera pose, previous
control, joints) as CasADi symbols, in the orders :data:`TASK_FIELDS` and :data:`OBSERVATION_FIELDS`; :func:`pack`,
:func:`task_vector`, :func:`observation_vector` and :class:`ObservationPacker` put a task's or an
observation's numbers in the same order (:mod:`mpcvs.mpc.models` predicts with the symbols).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..camera import pixel_to_normalized
from ..controller import Observation, ServoTask
from ..features.points import stack_points
from ..features.base import View


__all__ = ["ModelSymbols", "ObservationPacker", "observation_vector", "task_vector", "pack", "OBSERVATION_FIELDS",
           "TASK_FIELDS"]


#: The observation's fields the predictive controllers read, in the order of the parameter vector.
OBSERVATION_FIELDS = ("pixels", "depths", "points", "cMo", "wMc", "previous_control", "joints")
#: The task's fields, likewise (``intrinsics`` are the controller camera's).
TASK_FIELDS = ("desired_pixels", "desired_depths", "intrinsics", "dt", "target_points", "cdMo", "camera_mount")


@dataclass(frozen=True)
class ModelSymbols:
    """CasADi symbols of the task parameters and of one observation, for N points, named as the
    fields of :class:`~mpcvs.controller.ServoTask` and :class:`~mpcvs.controller.Observation`;
    the parameter vectors are laid out from these symbols (:func:`pack`), never by hand.

    Attributes
    ----------
    n : int
        The number of points N.
    desired_pixels, desired_depths, intrinsics, dt, target_points, cdMo, camera_mount : casadi.SX
        The task's: goal pixels (2N) and depths (N), ``(fx, fy, u0, v0, skew)``, period, target
        points (3 x N), goal pose (4 x 4), the camera's mounting on the rig (4 x 4,
        :meth:`~mpcvs.rigs.base.Rig.mount`: an arm's ``eMc`` or ``bMc``).
    pixels, depths, points, cMo, wMc, previous_control, joints : casadi.SX
        The observation's: pixels (2N), depths (N), points (3 x N), poses (4 x 4), previous control,
        the arm's joints (empty without an arm).
    """

    n: int
    desired_pixels: ca.SX
    desired_depths: ca.SX
    intrinsics: ca.SX
    dt: ca.SX
    target_points: ca.SX
    cdMo: ca.SX
    camera_mount: ca.SX
    pixels: ca.SX
    depths: ca.SX
    points: ca.SX
    cMo: ca.SX
    wMc: ca.SX
    previous_control: ca.SX
    joints: ca.SX

    @classmethod
    def create(cls, n: int, n_controls: int = 6, n_joints: int = 0) -> "ModelSymbols":
        """Fresh symbols, each named as its field, for ``n`` points, the control's and the joints' sizes.

        Parameters
        ----------
        n, n_controls, n_joints : int

        Returns
        -------
        ModelSymbols
        """
        return cls(n=n, desired_pixels=ca.SX.sym("desired_pixels", 2 * n), desired_depths=ca.SX.sym("desired_depths", n),
                   intrinsics=ca.SX.sym("intrinsics", 5), dt=ca.SX.sym("dt"),
                   target_points=ca.SX.sym("target_points", 3, n), cdMo=ca.SX.sym("cdMo", 4, 4),
                   camera_mount=ca.SX.sym("camera_mount", 4, 4),
                   pixels=ca.SX.sym("pixels", 2 * n), depths=ca.SX.sym("depths", n),
                   points=ca.SX.sym("points", 3, n), cMo=ca.SX.sym("cMo", 4, 4), wMc=ca.SX.sym("wMc", 4, 4),
                   previous_control=ca.SX.sym("previous_control", n_controls),
                   joints=ca.SX.sym("joints", n_joints))

    def layout(self, fields: tuple[str, ...]) -> dict[str, slice]:
        """Where each field's symbol sits in the vector that stacks ``fields``.

        Parameters
        ----------
        fields : tuple of str

        Returns
        -------
        dict of str to slice
        """
        out, start = {}, 0
        for name in fields:
            size = getattr(self, name).numel()
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def task(self) -> ca.SX:
        """Task parameters: the symbols of :data:`TASK_FIELDS`, stacked column by column."""
        return ca.vertcat(*[ca.vec(getattr(self, f)) for f in TASK_FIELDS])

    @property
    def observation(self) -> ca.SX:
        """Observation: the symbols of :data:`OBSERVATION_FIELDS`, stacked column by column."""
        return ca.vertcat(*[ca.vec(getattr(self, f)) for f in OBSERVATION_FIELDS])

    @property
    def intrinsics_tuple(self) -> tuple[Any, ...]:
        """The intrinsics as the tuple ``(fx, fy, u0, v0, skew)`` of scalar symbols (the kernels' argument)."""
        return tuple(self.intrinsics[i] for i in range(5))

    def measured_view(self) -> View:
        """The view of the measured pixels (normalized through the controller's camera), the
        estimated depths and the estimated pose.

        Returns
        -------
        View
        """
        x, y = pixel_to_normalized(self.pixels[0::2], self.pixels[1::2], self.intrinsics_tuple)
        return View(x, y, self.depths, self.cMo)

    def goal_view(self) -> View:
        """The view at the goal (desired pixels through the controller's camera, desired depths and
        pose).

        Returns
        -------
        View
        """
        xd, yd = pixel_to_normalized(self.desired_pixels[0::2], self.desired_pixels[1::2], self.intrinsics_tuple)
        return View(xd, yd, self.desired_depths, self.cdMo)

    def measured_features(self) -> ca.SX:
        r"""The normalized coordinates of the measured points, stacked :math:`(x_1, y_1, \dots, x_N, y_N)`.

        Returns
        -------
        casadi.SX
        """
        view = self.measured_view()
        return stack_points(view.x, view.y)

    def desired_features(self) -> ca.SX:
        """The normalized coordinates of the desired points, stacked.

        Returns
        -------
        casadi.SX
        """
        view = self.goal_view()
        return stack_points(view.x, view.y)


#: Fields stored as (4, 4) poses: flattened column by column, as CasADi stores a matrix symbol.
#: Every other field is an array of points or a vector, flattened point by point (row by row):
#: an (N, 3) array of points is the 3 x N symbol, an (N, 2) array of pixels the 2N vector.
POSE_FIELDS = frozenset({"cMo", "wMc", "cdMo", "camera_mount"})


def _flat(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    return arr.ravel(order="F") if name in POSE_FIELDS else arr.reshape(-1)


def pack(sym: ModelSymbols, fields: tuple[str, ...], source: Any, out: np.ndarray | None = None) -> np.ndarray:
    """The numeric vector of ``fields`` read by name from ``source`` (a task, an observation or a
    mapping), laid out as :meth:`ModelSymbols.layout` says; written into ``out`` if given.

    Parameters
    ----------
    sym : ModelSymbols
    fields : tuple of str
    source : object or dict
    out : numpy.ndarray, optional

    Returns
    -------
    numpy.ndarray
        Poses flattened column by column, points and vectors point by point (:data:`POSE_FIELDS`).
    """
    get = source.get if isinstance(source, dict) else (lambda name: getattr(source, name))
    layout = sym.layout(fields)
    out = np.zeros(sum(s.stop - s.start for s in layout.values())) if out is None else out
    for name, where in layout.items():
        if where.stop > where.start:  # an empty field (no joints) may be None
            out[where] = _flat(name, get(name))
    return out


def task_vector(task: ServoTask) -> np.ndarray:
    """Numeric task parameters (see :attr:`ModelSymbols.task`).

    Parameters
    ----------
    task : ServoTask

    Returns
    -------
    numpy.ndarray
    """
    values = {"desired_pixels": task.desired_pixels, "desired_depths": task.desired_depths,
              "intrinsics": task.camera.intrinsics, "dt": task.dt, "target_points": task.target_points,
              "cdMo": task.cdMo, "camera_mount": task.rig.mount()}
    return pack(ModelSymbols.create(task.n_points, task.control.dimension), TASK_FIELDS, values)


def observation_vector(observation: Observation) -> np.ndarray:
    """The numeric observation (see :attr:`ModelSymbols.observation`), as a new vector.

    Parameters
    ----------
    observation : Observation

    Returns
    -------
    numpy.ndarray
    """
    joints = 0 if observation.joints is None else np.asarray(observation.joints).size
    packer = ObservationPacker(observation.pixels.shape[0], np.asarray(observation.previous_control).size, joints)
    return packer(observation).copy()


class ObservationPacker:
    """Writes observations into the parameter vector of one problem, by field name: called with an
    observation, it writes its fields into ``vector`` (reused) and returns it.

    Parameters
    ----------
    n_points, n_controls, n_joints : int
        The sizes of the problem (its points, its control, its joint readings).
    """

    def __init__(self, n_points: int, n_controls: int, n_joints: int = 0):
        sym = ModelSymbols.create(n_points, n_controls, n_joints)
        self._fields = [(name, where) for name, where in sym.layout(OBSERVATION_FIELDS).items()
                        if where.stop > where.start]
        self.vector = np.zeros(sym.observation.numel())

    def __call__(self, observation: Observation) -> np.ndarray:
        for name, where in self._fields:
            self.vector[where] = _flat(name, getattr(observation, name))
        return self.vector
