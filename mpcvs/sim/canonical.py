"""Canonical benchmark tasks after Gans, Corke and Hutchinson (performance tests for visual servo
control systems), as a parametrised family of scenarios, and the pure-rotation comparison of
Allibert, Courtial and Chaumette (predictive control for constrained IBVS).

Every task starts from the same goal: a 0.3 m square, fronto-parallel and centred 1 m ahead of a
640 x 480 camera with f = 800 px. The initial pose is the goal pose displaced by one motion of the
camera, at several magnitudes:

* ``optical-axis-rotation``: the camera turned about its optical axis by the magnitude (degrees);
  the classical test of IBVS's camera retreat (180 degrees is the Chaumette conundrum);
* ``optical-axis-translation``: the camera moved along its optical axis by the magnitude (m,
  positive backwards, away from the target);
* ``perpendicular-rotation``: the camera turned about its own y axis (perpendicular to the
  optical axis, through the camera centre) by the magnitude (degrees); the target moves sideways
  in the image and IBVS couples the rotation with a translation;
* ``general-motion``: a translation of (0.05, -0.04, -0.3) m (backwards) and a rotation of (3, -3, 60) degrees
  (roll, pitch, yaw), both scaled by the magnitude.

One definition, two uses: :func:`canonical_scenario` builds a scenario in Python, and
:func:`write_canonical_problems` writes the same tables as TOML files (``problems/canonical/``,
one per task and magnitude, so that ``mpcvs run``/``compare``/``sweep`` take them); a test checks
that the committed files are the generator's. The magnitudes keep every feature inside the image at
the start; as in the tests' paper, a feature leaving the image ends the run (``stop_on_lost``).

:data:`ALLIBERT_CONTROLLERS` is the comparison of the pure-rotation table: IBVS with the current,
desired and mean interaction matrices against the local-model QP-MPC at N = 1, 10 and 20, to run
with :func:`mpcvs.analysis.campaign.compare` over the ``optical-axis-rotation`` family.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import ConfigurationError
from ..geometry import homogeneous, pose_inverse, rotation_from_rpy, thetau_from_rotation
from .scenario import Scenario

__all__ = ["CANONICAL_TASKS", "ALLIBERT_CONTROLLERS", "canonical_table", "canonical_scenario", "canonical_suite",
           "canonical_toml", "write_canonical_problems"]

#: Each task and its magnitudes (degrees for rotations, metres for the translation, a scale for
#: the general motion).
CANONICAL_TASKS: dict[str, tuple[float, ...]] = {
    "optical-axis-rotation": (30.0, 60.0, 90.0, 120.0, 150.0, 170.0),
    "optical-axis-translation": (-0.4, -0.2, 0.25, 0.5, 1.0),
    "perpendicular-rotation": (4.0, 8.0, 12.0),
    "general-motion": (0.25, 0.5, 1.0),
}

#: IBVS (current, desired, mean L) against the local-model QP-MPC at N = 1, 10, 20 (Allibert et al.).
ALLIBERT_CONTROLLERS: tuple[str, ...] = ("ibvs-current", "ibvs-desired", "ibvs-mean", "qp-mpc:horizon=1",
                                         "qp-mpc:horizon=10", "qp-mpc:horizon=20")

_GOAL_DEPTH = 1.0
_GENERAL_TRANSLATION = np.array([0.05, -0.04, -0.3])
_GENERAL_RPY_DEG = np.array([3.0, -3.0, 60.0])


def _camera_motion(task: str, magnitude: float) -> np.ndarray:
    """The pose ``c*Mc`` of the initial camera in the goal camera's frame."""
    if task == "optical-axis-rotation":
        return homogeneous(rotation_from_rpy(0.0, 0.0, np.radians(magnitude)), np.zeros(3))
    if task == "optical-axis-translation":
        return homogeneous(np.eye(3), np.array([0.0, 0.0, -magnitude]))
    if task == "perpendicular-rotation":
        return homogeneous(rotation_from_rpy(0.0, np.radians(magnitude), 0.0), np.zeros(3))
    rpy = np.radians(_GENERAL_RPY_DEG * magnitude)
    return homogeneous(rotation_from_rpy(*rpy), _GENERAL_TRANSLATION * magnitude)


def _name(task: str, magnitude: float) -> str:
    return f"gch-{task}-" + f"{magnitude:g}".replace("-", "m")


def canonical_table(task: str, magnitude: float) -> dict[str, Any]:
    """The scenario tables of one task at one magnitude.

    Parameters
    ----------
    task : str
        One of the canonical tasks (module docstring).
    magnitude : float
        Its magnitude, one of the task's.

    Returns
    -------
    dict
        The tables, as :func:`~mpcvs.sim.loader.scenario_from_dict` reads them.
    """
    if task not in CANONICAL_TASKS:
        raise ConfigurationError(f"task = {task!r}: must be one of {tuple(CANONICAL_TASKS)}")
    if not isinstance(magnitude, (int, float)) or isinstance(magnitude, bool) or not np.isfinite(magnitude):
        raise ConfigurationError(f"magnitude = {magnitude!r}: must be a finite number")
    cdMo = homogeneous(np.eye(3), np.array([0.0, 0.0, _GOAL_DEPTH]))
    cMo = pose_inverse(_camera_motion(task, float(magnitude))) @ cdMo
    thetau = np.degrees(thetau_from_rotation(cMo[:3, :3]))
    unit = {"optical-axis-translation": "m", "general-motion": "x"}.get(task, "degrees")
    return {
        "name": _name(task, magnitude),
        "description": f"Gans-Corke-Hutchinson test '{task}', magnitude {magnitude:g} {unit}: the goal is a 0.3 m "
                       "square centred 1 m ahead (mpcvs.sim.canonical).",
        "controllers": list(ALLIBERT_CONTROLLERS[:3]) + ["pbvs"],
        "camera": {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480},
        "target": {"shape": "square", "side": 0.3},
        "initial": {"translation": [round(float(v), 12) + 0.0 for v in cMo[:3, 3]],
                    "thetau_deg": [round(float(v), 12) + 0.0 for v in thetau]},
        "desired": {"translation": [0.0, 0.0, _GOAL_DEPTH]},
        "simulation": {"dt": 0.05, "duration": 20.0, "tolerance_px": 0.5, "stop_on_lost": True},
    }


def canonical_scenario(task: str, magnitude: float) -> Scenario:
    """The scenario of one task at one magnitude (module docstring).

    Parameters
    ----------
    task : str
        One of the canonical tasks (module docstring).
    magnitude : float
        Its magnitude, one of the task's.

    Returns
    -------
    Scenario
        The scenario.
    """
    from .loader import scenario_from_dict

    return scenario_from_dict(canonical_table(task, magnitude))


def canonical_suite(tasks: Sequence[str] | None = None) -> list[Scenario]:
    """Every task at every magnitude.

    Parameters
    ----------
    tasks : sequence of str, optional
        Only these tasks (all by default).

    Returns
    -------
    list of Scenario
        One scenario per task and magnitude.
    """
    return [canonical_scenario(task, m) for task in (tasks or CANONICAL_TASKS) for m in CANONICAL_TASKS[task]]


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def canonical_toml(task: str, magnitude: float) -> str:
    """The TOML text of :func:`canonical_table` (what ``problems/canonical/`` holds).

    Parameters
    ----------
    task : str
        One of the canonical tasks (module docstring).
    magnitude : float
        Its magnitude, one of the task's.

    Returns
    -------
    str
        The scenario file's text.
    """
    table = canonical_table(task, magnitude)
    lines = ["# generated by mpcvs.sim.canonical.write_canonical_problems: edit the generator, not this file"]
    lines += [f"{key} = {_toml_value(value)}" for key, value in table.items() if not isinstance(value, dict)]
    for key, value in table.items():
        if isinstance(value, dict):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def write_canonical_problems(folder: str | Path) -> list[Path]:
    """Write one TOML file per task and magnitude into ``folder``.

    Parameters
    ----------
    folder : str or Path
        Where to write them (created).

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for task, magnitudes in CANONICAL_TASKS.items():
        for magnitude in magnitudes:
            path = folder / f"{_name(task, magnitude)}.toml"
            path.write_text(canonical_toml(task, magnitude), encoding="utf-8")
            paths.append(path)
    return paths


if __name__ == "__main__":  # python -m mpcvs.sim.canonical problems/canonical
    import sys

    for written in write_canonical_problems(sys.argv[1] if len(sys.argv) > 1 else "problems/canonical"):
        print(written)
