r"""The declared distribution of a Monte Carlo sweep: initial poses, noise and calibration errors.

Sample :math:`i` of a sweep with seed :math:`s` perturbs the scenario's initial pose
:math:`{}^c M_o` by a displacement drawn from its own stream
(``SeedSequence(s, spawn_key=(i, 0))``):

.. math:: {}^{c} M_o^{(i)} = \begin{bmatrix} R(\delta r) & \delta t \\ 0 & 1 \end{bmatrix} {}^c M_o ,
   \qquad \delta t_j = t_j\, \varepsilon_j ,\quad \delta r_j = r_j\, \varepsilon_{3+j}

(a rotation about the camera centre, :math:`R = R_z R_y R_x` of the roll-pitch-yaw offsets, and a
translation, both in the camera frame), with :math:`\varepsilon` uniform on :math:`[-1, 1]`
(``law = "uniform"``: ``translation`` and ``rotation_deg`` are half-widths) or standard normal
(``law = "normal"``: they are standard deviations). A draw that puts a feature outside the image
(closer than ``visible_margin_px`` to its border) or a point closer than the camera plane is
rejected and drawn again from the same stream, up to ``max_tries`` times. The run's
:class:`~mpcvs.sim.settings.Noise` has the distribution's levels (the scenario's where a level is
not given) and the seed ``SeedSequence(s, spawn_key=(i, 1))`` draws: every controller of a sweep
sees the same poses and the same noise for the same sample (common random numbers), and sample
:math:`i` is the same whatever the number of samples, workers or the order they run in.

In a TOML file the distribution is the ``[distribution]`` table (:func:`load_distribution`)::

    [distribution]
    law = "uniform"
    translation = [0.05, 0.05, 0.1]      # m
    rotation_deg = [5, 5, 30]
    pixel_std = 0.5                      # px
    depth_error = 0.1                    # relative
    focal_error = 0.02                   # relative
    principal_point_error = 5.0          # px
    visible_margin_px = 0
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError, ScenarioError
from ..geometry import homogeneous, rotation_from_rpy, transform_points
from ..sim.fields import Table
from ..sim.scenario import Scenario
from ..sim.settings import Noise
from ..validation import check_choice, check_integer, check_number

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["SweepDistribution", "Sample", "draw_sample", "draw_samples", "load_distribution",
           "distribution_from_dict", "LAWS"]

LAWS = ("uniform", "normal")
_LEVELS = ("pixel_std", "depth_error", "focal_error", "principal_point_error")


@dataclass(frozen=True)
class SweepDistribution:
    """Where the initial poses of a sweep come from, and its noise levels (module docstring).

    Attributes
    ----------
    translation : (3,) m
        Half-widths (uniform) or standard deviations (normal) of the translation offset, >= 0.
    rotation_deg : (3,) degrees
        The same for the roll, pitch and yaw offsets, >= 0.
    law : {"uniform", "normal"}
    pixel_std, depth_error, focal_error, principal_point_error : float or None
        Noise levels of every run (:class:`~mpcvs.sim.settings.Noise`); None keeps the scenario's.
    visible_margin_px : float
        A drawn initial pose must keep every feature this far inside the image (px, >= 0).
    max_tries : int
        Draws per sample before the distribution is declared incompatible with the scenario.
    """

    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    law: str = "uniform"
    pixel_std: float | None = None
    depth_error: float | None = None
    focal_error: float | None = None
    principal_point_error: float | None = None
    visible_margin_px: float = 0.0
    max_tries: int = 1000

    def __post_init__(self) -> None:
        for name in ("translation", "rotation_deg"):
            value = getattr(self, name)
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ConfigurationError(f"distribution.{name} = {value!r}: must be 3 numbers") from None
            if arr.shape != (3,) or not np.isfinite(arr).all() or (arr < 0).any():
                raise ConfigurationError(f"distribution.{name} = {value!r}: must be 3 finite numbers >= 0")
            object.__setattr__(self, name, tuple(float(v) for v in arr))
        check_choice("distribution.law", self.law, LAWS)
        for name in _LEVELS:
            if getattr(self, name) is not None:
                check_number(f"distribution.{name}", getattr(self, name), minimum=0.0)
        check_number("distribution.visible_margin_px", self.visible_margin_px, minimum=0.0)
        check_integer("distribution.max_tries", self.max_tries, minimum=1)

    def settings(self) -> dict[str, Any]:
        """The distribution as plain JSON values (for a sweep's metadata).

        Returns
        -------
        dict
            Its fields.
        """
        return asdict(self)

    def noise(self, scenario: Scenario, seed: int) -> Noise:
        """The noise of a run: these levels (the scenario's where None) and ``seed``.

        Parameters
        ----------
        scenario : Scenario
            The scenario swept.
        seed : int
            Seed of the run's noise streams.

        Returns
        -------
        Noise
            The run's noise.
        """
        levels = {name: getattr(scenario.noise, name) if getattr(self, name) is None else getattr(self, name)
                  for name in _LEVELS}
        return Noise(**levels, seed=seed)


@dataclass(frozen=True)
class Sample:
    """One draw of a sweep: its index, the pose offsets (m, degrees), the initial pose and the
    noise seed.

    Parameters
    ----------
    index : int
        Index of the draw.
    offset : tuple of float
        Pose offsets (m for translation, degrees for rotation).
    initial_pose : numpy.ndarray, shape (4, 4)
        The initial pose drawn.
    noise_seed : int
        Seed of its noise.
    tries : int
        Draws it took (rejected draws included).
    """

    index: int
    offset: tuple[float, float, float, float, float, float]
    initial_pose: np.ndarray
    noise_seed: int
    tries: int


def _visible(scenario: Scenario, cMo: np.ndarray, margin: float) -> bool:
    points = transform_points(cMo, scenario.target_points)
    if points[:, 2].min() <= scenario.simulation.camera_plane:
        return False
    return bool(scenario.camera.border_distance(scenario.camera.project(points)).min() >= margin)


def draw_sample(scenario: Scenario, distribution: SweepDistribution, seed: int, index: int) -> Sample:
    """Sample ``index`` of a sweep with ``seed`` (module docstring); the same for every call.

    Parameters
    ----------
    scenario : Scenario
        The scenario swept.
    distribution : SweepDistribution
        What is drawn.
    seed : int
        Seed of the sweep.
    index : int
        Index of the sample.

    Returns
    -------
    Sample
        The sample.

    Raises
    ------
    ConfigurationError
        Naming the distribution when ``max_tries`` draws all hid a feature.
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, 0)))
    noise_seed = int(np.random.SeedSequence(seed, spawn_key=(index, 1)).generate_state(1)[0])
    scale = np.array(distribution.translation + distribution.rotation_deg)
    for tries in range(1, distribution.max_tries + 1):
        eps = rng.uniform(-1.0, 1.0, 6) if distribution.law == "uniform" else rng.standard_normal(6)
        offset = scale * eps
        displacement = homogeneous(rotation_from_rpy(*np.radians(offset[3:])), offset[:3])
        cMo = displacement @ scenario.initial_pose
        if _visible(scenario, cMo, distribution.visible_margin_px):
            return Sample(index, tuple(float(v) for v in offset), cMo, noise_seed, tries)
    raise ConfigurationError(
        f"distribution {distribution.settings()}: {distribution.max_tries} draws of sample {index} all put a "
        f"feature of scenario {scenario.name!r} outside the image (margin {distribution.visible_margin_px} px) "
        "or behind the camera; narrow the distribution")


def draw_samples(scenario: Scenario, distribution: SweepDistribution, seed: int, count: int) -> list[Sample]:
    """Samples ``0 .. count-1`` (:func:`draw_sample`).

    Parameters
    ----------
    scenario : Scenario
        The scenario swept.
    distribution : SweepDistribution
        What is drawn.
    seed : int
        Seed of the sweep.
    count : int
        Number of samples.

    Returns
    -------
    list of Sample
        The samples.
    """
    check_integer("samples", count, minimum=1)
    check_integer("seed", seed, minimum=0)
    return [draw_sample(scenario, distribution, seed, i) for i in range(count)]


def distribution_from_dict(data: Any, source: str | None = None) -> SweepDistribution:
    """A :class:`SweepDistribution` from the ``[distribution]`` table (module docstring).

    Parameters
    ----------
    data : dict
        The table.
    source : str, optional
        Where it came from (for the error messages).

    Returns
    -------
    SweepDistribution
        The distribution.
    """
    t = Table(data, "distribution", source)
    kwargs: dict[str, Any] = {
        "translation": tuple(t.array("translation", np.zeros(3), shape=(3,))),
        "rotation_deg": tuple(t.array("rotation_deg", np.zeros(3), shape=(3,))),
        "law": t.string("law", "uniform", choices=LAWS),
        "visible_margin_px": t.number("visible_margin_px", 0.0, minimum=0.0),
        "max_tries": t.integer("max_tries", 1000, positive=True),
    }
    for name in ("translation", "rotation_deg"):
        if min(kwargs[name]) < 0:
            t.fail(name, "must be >= 0 (half-widths or standard deviations)")
    for name in _LEVELS:
        kwargs[name] = t.number(name, None, minimum=0.0)
    t.done()
    return SweepDistribution(**kwargs)


def load_distribution(path: str | Path) -> SweepDistribution:
    """Read the ``[distribution]`` table of a TOML file; errors name the file and the field.

    Parameters
    ----------
    path : str or pathlib.Path
        The TOML file.

    Returns
    -------
    SweepDistribution
        The distribution.
    """
    source = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError("<file>", source, f"cannot be read: {exc.strerror}", source) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError("<file>", source, f"is not valid TOML: {exc}", source) from None
    root = Table(data, "", source)
    distribution = distribution_from_dict(root.raw("distribution"), source)
    root.done()
    return distribution
