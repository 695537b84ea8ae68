r"""Switched IBVS / PBVS control (Gans and Hutchinson; seed 003 Sec. IV-D, seed 004): the control is
partitioned along the time axis, a decision rule on the Lyapunov functions of the two laws choosing
which one drives the camera.

With the image error :math:`e_s = s - s^*` (normalized points) and the pose error
:math:`e_p = ({}^{c^*}t_c, \theta u)`, the two Lyapunov functions are

.. math:: V_s = \tfrac12\|e_s\|^2, \qquad V_p = \tfrac12\|e_p\|^2 ,

each decreasing under its own law (:math:`\dot V = -\lambda\|e\|^2` for the exact interaction
matrix) but not necessarily under the other. The run starts with PBVS (the straight camera path).
The rule, with :math:`V^{ref}` the value of a function when the current law took over:

* PBVS active: switch to IBVS when :math:`V_s > \gamma_s V_s^{ref}` -- the image error has grown:
  features are drifting towards the border;
* IBVS active: switch back to PBVS when :math:`V_p > \gamma_p V_p^{ref}` -- the camera is moving
  away from its goal pose (the retreat of the conundrum).

The Lyapunov rule alone sees a point heading for the border only once :math:`V_s` has grown by
:math:`\gamma_s`, which can be after the point has left the image. A second rule therefore
watches the predicted border distance. With :math:`\hat L_s` the IBVS law's point interaction
matrix (its depth estimate), the pixel Jacobian :math:`J_p` of the camera and the twist
:math:`\xi_\ell` each law commands, the pixels predicted a look-ahead :math:`T` ahead under law
:math:`\ell` and their border distance are

.. math:: \hat p_\ell = p + T\,J_p\hat L_s\xi_\ell, \qquad
          d_\ell = \min_i \min(\hat u_i,\; W - \hat u_i,\; \hat v_i,\; H - \hat v_i)

(first order in T: :math:`\dot s = \hat L_s\xi`; :math:`d_\ell < 0` is a point predicted out of
the image). A law is *border-critical* when :math:`d_\ell < b` (``border`` px). Then

* the active law is border-critical and the other is not (:math:`d_{other} \ge b`): switch at once,
  without waiting for the hysteresis or the dwell;
* a Lyapunov switch to a law that is border-critical, while the active law is not, is withheld.

:math:`\gamma > 1` is the hysteresis: right after a switch the other function has to grow by a
factor :math:`\gamma` before the law changes again, and at least ``dwell`` steps pass between two
switches. Both laws are evaluated at every step (one compiled call each); every switch is
reported in the step's message (``run.meta["step_messages"]``) and kept in :attr:`SwitchedLaw.switches`.
With points not visible both laws run on what they still see (:mod:`mpcvs.laws.visible`) and the
border rule predicts the visible points.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..compiled import Backend
from ..controller import Command, Observation, ServoTask, require
from ..features.pose import PoseFeatures
from ..validation import check_number
from .common import DEFAULT_LAW_GAIN, AdaptiveGain
from .proportional import ProportionalLaw
from .through_rig import TwistLaw
from .visible import lost_points

__all__ = ["SwitchedLaw"]


class SwitchedLaw(TwistLaw):
    """IBVS and PBVS switched by their Lyapunov functions (module docstring).

    Parameters
    ----------
    gain : float or AdaptiveGain
        :math:`\\lambda` of both laws.
    image_factor, pose_factor : float
        :math:`\\gamma_s`, :math:`\\gamma_p` (> 1).
    dwell : int
        Fewest steps between two Lyapunov switches (>= 1).
    border : float or None
        :math:`b` (px, >= 0): the predicted border distance below which a law is border-critical;
        None switches on the Lyapunov functions alone (the rule before issue 22).
    lookahead : float
        :math:`T` (s, > 0) of the prediction; None is 10 control periods.
    max_linear, max_angular, backend, name
        As for :class:`~mpcvs.laws.proportional.ProportionalLaw`.
    """

    def __init__(self, *, gain: float | AdaptiveGain = DEFAULT_LAW_GAIN, image_factor: float = 1.2, pose_factor: float = 1.2,
                 dwell: int = 5, border: float | None = 20.0, lookahead: float | None = None, max_linear: float = math.inf, max_angular: float = math.inf,
                 backend: Backend = "auto", name: str | None = None):
        for field, value in (("image_factor", image_factor), ("pose_factor", pose_factor)):
            require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 1, field, value, "must be a finite number > 1 (the hysteresis)")
        require(isinstance(dwell, int) and not isinstance(dwell, bool) and dwell >= 1, "dwell", dwell,
                "must be an integer >= 1 (steps)")
        self.border = None if border is None else check_number("border", border, minimum=0.0)
        self.lookahead = None if lookahead is None else check_number("lookahead", lookahead, positive=True)
        common = dict(gain=gain, max_linear=max_linear, max_angular=max_angular, backend=backend)
        self.ibvs = ProportionalLaw(features="points", name="ibvs", **common)
        self.pbvs = ProportionalLaw(features=PoseFeatures("cdMc"), name="pbvs", **common)
        self.factors = {"ibvs": float(image_factor), "pbvs": float(pose_factor)}
        self.dwell = dwell
        self.name = name or "switched"
        self.active = "pbvs"
        #: (step, time, from, to, V_s, V_p) of every switch of the last run.
        self.switches: list[tuple[int, float, str, str, float, float]] = []

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return self.ibvs.needs(task) | self.pbvs.needs(task)

    def task_features(self, task: ServoTask) -> Any:
        return self.ibvs.task_features(task)

    def reset_twist(self, task: ServoTask) -> None:
        self.ibvs.reset(task)
        self.pbvs.reset(task)
        self.active = "pbvs"
        self.switches = []
        self._reference: dict[str, float] | None = None
        self._step = 0
        self._last_switch = -self.dwell
        self._camera = task.camera
        self._horizon = 10 * task.dt if self.lookahead is None else self.lookahead

    def predicted_border_distance(self, observation: Observation, l_s: np.ndarray, twist: np.ndarray) -> float:
        """:math:`d_\\ell` (px) of the module docstring for the twist ``twist``."""
        visible = ~lost_points(observation)  # l_s: the rows of the visible points
        motion = (l_s @ twist).reshape(-1, 2) @ self._camera.pixel_jacobian.T
        predicted = np.asarray(observation.pixels, float)[visible] + self._horizon * motion
        return float(self._camera.border_distance(predicted).min())

    def _border_distances(self, observation: Observation, commands: dict[str, Command]) -> dict[str, float] | None:
        l_s, visible = commands["ibvs"].interaction, ~lost_points(observation)
        if self.border is None or l_s is None or l_s.shape[0] != 2 * visible.sum() or not visible.any():
            return None
        distances = {law: self.predicted_border_distance(observation, l_s, command.control)
                     for law, command in commands.items()}
        return distances if all(math.isfinite(d) for d in distances.values()) else None

    def _switch(self, observation: Observation, values: dict[str, float], reason: str) -> str:
        previous = self.active
        self.active = "ibvs" if previous == "pbvs" else "pbvs"
        self._reference = dict(values)
        self._last_switch = self._step
        self.switches.append((self._step, observation.time, previous, self.active, values["ibvs"], values["pbvs"]))
        return (f"switch {previous} -> {self.active} at t = {observation.time:.3g} s: {reason} "
                f"(V_s = {values['ibvs']:.4g}, V_p = {values['pbvs']:.4g})")

    def twist_step(self, observation: Observation) -> Command:
        commands = {"ibvs": self.ibvs.step(observation), "pbvs": self.pbvs.step(observation)}
        values = {law: 0.5 * float(np.sum(getattr(self, law).last_error ** 2)) for law in ("ibvs", "pbvs")}
        if self._reference is None:
            self._reference = dict(values)
        message = ""
        other = "ibvs" if self.active == "pbvs" else "pbvs"  # also the function the active law may increase
        distances = self._border_distances(observation, commands)
        critical = ({law: d < self.border for law, d in distances.items()} if distances is not None
                    else {"ibvs": False, "pbvs": False})
        if critical[self.active] and not critical[other]:
            message = self._switch(observation, values,
                                   f"predicted border distance {distances[self.active]:.4g} px < {self.border:g} "
                                   f"under {self.active}, {distances[other]:.4g} px under {other}")
        elif (self._step - self._last_switch >= self.dwell and math.isfinite(values[other])
                and values[other] > self.factors[other] * self._reference[other]
                and (critical[self.active] or not critical[other])):
            symbol = "V_s" if other == "ibvs" else "V_p"
            reason = f"{symbol} = {values[other]:.4g} > {self.factors[other]:g} x {self._reference[other]:.4g}"
            message = self._switch(observation, values, reason)
        self._step += 1
        command = commands[self.active]
        if message:
            command.message = f"{message}; {command.message}" if command.message else message
        return command

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "image_factor": self.factors["ibvs"], "pose_factor": self.factors["pbvs"],
                "dwell": self.dwell, "border": self.border, "lookahead": self.lookahead,
                "ibvs": self.ibvs.settings(), "pbvs": self.pbvs.settings()}
