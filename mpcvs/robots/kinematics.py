r"""Forward kinematics and geometric Jacobians of a serial chain, for NumPy and CasADi.

The chain is :math:`{}^bM_e(q) = B\;\prod_i P_i\,J_i(q_i + o_i)\,Q_i\;T` with the base and tool
poses :math:`B, T` and the joints of :mod:`mpcvs.robots.joints`. Let
:math:`F_i = B \prod_{k<i} (P_k J_k Q_k)\, P_i` be the frame in which joint i acts, :math:`z_i`
its axis (in the base frame) and :math:`p_i` its origin, :math:`p_e` the origin of
:math:`{}^bM_e`. The geometric Jacobian in the base frame (Siciliano et al., *Robotics:
Modelling, Planning and Control*, eq. 3.30; twist order [v, w] of DESIGN.md) has the columns

.. math::
    {}^bJ_e^{(i)} = \begin{pmatrix} z_i \times (p_e - p_i) \\ z_i \end{pmatrix} \text{ (revolute)},
    \qquad \begin{pmatrix} z_i \\ 0 \end{pmatrix} \text{ (prismatic)},

so :math:`({}^b v_e, {}^b\omega_e) = {}^bJ_e\,\dot q` with :math:`{}^b v_e` the velocity of the
end-effector origin. In the end-effector frame (ViSP's ``eJe``), the body twist:

.. math:: {}^eJ_e = \begin{pmatrix} {}^eR_b & 0 \\ 0 & {}^eR_b \end{pmatrix} {}^bJ_e .

Every function takes ``q`` as a NumPy 1-D array (returns NumPy) or a CasADi column (returns the
expression); the joints, base and tool are constant NumPy data.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

from ..backend import ops_for
from ..geometry import skew
from .joints import Joint, constant, joint_motion

__all__ = ["Kinematics", "joint_frames", "forward_kinematics", "jacobian_base",
           "jacobian_end_effector", "kinematics"]


class Kinematics(NamedTuple):
    """Pose of the end effector in the base ``bMe`` and its Jacobians ``bJe``, ``eJe`` (6 x n).

    Parameters
    ----------
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of the end effector in the base.
    bJe : numpy.ndarray or casadi.SX, shape (6, n)
        Jacobian in the base frame.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Jacobian in the end-effector frame.
    """

    bMe: Any
    bJe: Any
    eJe: Any


def _constants(joints: Sequence[Joint], base: np.ndarray | None, tool: np.ndarray | None
               ) -> list[np.ndarray]:
    """Constant poses between motions: ``B P_0``, ``Q_0 P_1``, ..., ``Q_{n-1} T``."""
    base = np.eye(4) if base is None else np.asarray(base, float)
    tool = np.eye(4) if tool is None else np.asarray(tool, float)
    if not joints:
        return [base @ tool]
    out = [base @ joints[0].pre]
    out += [a.post @ b.pre for a, b in zip(joints[:-1], joints[1:])]
    out.append(joints[-1].post @ tool)
    return out


def joint_frames(joints: Sequence[Joint], q: Any, base: np.ndarray | None = None,
                 tool: np.ndarray | None = None) -> tuple[list[Any], Any]:
    """Frames :math:`F_i` in which the joints act (in the base frame) and :math:`{}^bM_e`.

    Parameters
    ----------
    joints : sequence of Joint
        The chain, base to tool.
    q : array_like or casadi.SX, shape (n,)
        Joint positions (rad or m).
    base : numpy.ndarray, shape (4, 4), optional
        Pose of the first joint's frame in the base.
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of the tool in the last joint's frame.

    Returns
    -------
    frames : list
        The frames :math:`F_i` (4 x 4 each).
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        The tool pose.
    """
    ops = ops_for(q)
    consts = [constant(c, ops.symbolic) for c in _constants(joints, base, tool)]
    pose = consts[0]
    frames = []
    for i, joint in enumerate(joints):
        frames.append(pose)
        pose = pose @ joint_motion(joint, q[i]) @ consts[i + 1]
    return frames, pose


def forward_kinematics(joints: Sequence[Joint], q: Any, base: np.ndarray | None = None,
                       tool: np.ndarray | None = None) -> Any:
    """Pose :math:`{}^bM_e(q)` of the tool frame in the base frame (4 x 4).

    Parameters
    ----------
    joints : sequence of Joint
        The chain, base to tool.
    q : array_like or casadi.SX, shape (n,)
        Joint positions (rad or m).
    base : numpy.ndarray, shape (4, 4), optional
        Pose of the first joint's frame in the base.
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of the tool in the last joint's frame.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (4, 4)
        The pose bMe.
    """
    return joint_frames(joints, q, base, tool)[1]


def _columns(ops: Any, joints: Sequence[Joint], frames: list[Any], pose: Any) -> Any:
    symbolic = ops.symbolic
    p_e = pose[:3, 3]
    cols = []
    for joint, frame in zip(joints, frames):
        z = frame[:3, :3] @ constant(joint.axis.reshape(3, 1) if symbolic else joint.axis, symbolic)
        if joint.revolute:
            # z x r as [z]x r: numpy.cross costs ~100 us per call at this size
            cols.append(ops.vcat([skew(z) @ (p_e - frame[:3, 3]), z]))
        else:
            cols.append(ops.vcat([z, ops.zeros(3)]))
    if symbolic:
        return ops.hcat(cols)
    return np.stack(cols, axis=1) if cols else np.zeros((6, 0))


def jacobian_base(joints: Sequence[Joint], q: Any, base: np.ndarray | None = None,
                  tool: np.ndarray | None = None) -> Any:
    """Geometric Jacobian :math:`{}^bJ_e(q)` (6 x n, module docstring).

    Parameters
    ----------
    joints : sequence of Joint
        The chain, base to tool.
    q : array_like or casadi.SX, shape (n,)
        Joint positions (rad or m).
    base : numpy.ndarray, shape (4, 4), optional
        Pose of the first joint's frame in the base.
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of the tool in the last joint's frame.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, n)
        The Jacobian bJe.
    """
    return kinematics(joints, q, base, tool).bJe


def _to_end_effector(ops: Any, pose: Any, jac: Any) -> Any:
    r_t = pose[:3, :3].T
    top, bottom = r_t @ jac[:3, :], r_t @ jac[3:, :]
    return ops.vcat([top, bottom]) if ops.symbolic else np.vstack([top, bottom])


def jacobian_end_effector(joints: Sequence[Joint], q: Any, base: np.ndarray | None = None,
                          tool: np.ndarray | None = None) -> Any:
    """Jacobian :math:`{}^eJ_e(q)` of the end-effector body twist (6 x n, module docstring).

    Parameters
    ----------
    joints : sequence of Joint
        The chain, base to tool.
    q : array_like or casadi.SX, shape (n,)
        Joint positions (rad or m).
    base : numpy.ndarray, shape (4, 4), optional
        Pose of the first joint's frame in the base.
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of the tool in the last joint's frame.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, n)
        The Jacobian eJe.
    """
    return kinematics(joints, q, base, tool).eJe


def kinematics(joints: Sequence[Joint], q: Any, base: np.ndarray | None = None,
               tool: np.ndarray | None = None) -> Kinematics:
    """``bMe``, ``bJe`` and ``eJe`` from one pass over the chain.

    Parameters
    ----------
    joints : sequence of Joint
        The chain, base to tool.
    q : array_like or casadi.SX, shape (n,)
        Joint positions (rad or m).
    base : numpy.ndarray, shape (4, 4), optional
        Pose of the first joint's frame in the base.
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of the tool in the last joint's frame.

    Returns
    -------
    Kinematics
        bMe, bJe and eJe.
    """
    ops = ops_for(q)
    frames, pose = joint_frames(joints, q, base, tool)
    b_j_e = _columns(ops, joints, frames, pose)
    return Kinematics(pose, b_j_e, _to_end_effector(ops, pose, b_j_e))
