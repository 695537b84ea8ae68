"""Sweeps at the cost of their steps (issue 19 item 4): the per-sample shortcuts (the sample's
scenario without a second validation, noise streams seeded on first use, the plant's compiled
functions remembered per rig) change no number: a small sweep's rows equal the rows main's code
wrote before them (tests/data/sweep_rows_main.csv, recorded at commit defa481 with
``float_format="%.17g"``), and the lazy streams draw what NumPy's spawned generators draw."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mpcvs.analysis.distribution import SweepDistribution
from mpcvs.analysis.sweep import Sweep, deterministic_columns, run_sweep, sample_scenario
from mpcvs.sim import load_scenario
from mpcvs.sim.scenario import Scenario
from mpcvs.sim.settings import NOISE_STREAMS, noise_streams

HERE = Path(__file__).resolve().parent
PROBLEMS = HERE.parent / "problems"
DISTRIBUTION = SweepDistribution(translation=(0.04, 0.04, 0.1), rotation_deg=(5.0, 5.0, 30.0), pixel_std=0.1,
                                 depth_error=0.05, focal_error=0.01, visible_margin_px=20.0)


def test_sweep_rows_equal_mains(tmp_path: Path) -> None:
    """Two classical controllers on 12 samples: every deterministic column bit for bit."""
    sweep = Sweep(load_scenario(PROBLEMS / "square-general.toml"), ("ibvs-current", "pbvs"), DISTRIBUTION,
                  samples=12, seed=3)
    frame = run_sweep(sweep, tmp_path / "s.csv", workers=1, progress=False)
    ours = tmp_path / "ours.csv"
    frame[deterministic_columns(frame.columns)].to_csv(ours, index=False, float_format="%.17g")
    assert ours.read_text() == (HERE / "data" / "sweep_rows_main.csv").read_text()
    assert frame["converged"].sum() > 0  # the rows are runs, not failures


def test_lazy_streams_draw_numpys_spawned_generators() -> None:
    """Each source's generator is default_rng(SeedSequence(seed).spawn(...)[i]), made on first
    use, in any order; a name that is not a source is a KeyError."""
    seed = 2024
    children = np.random.SeedSequence(seed).spawn(len(NOISE_STREAMS))
    streams = noise_streams(seed)
    assert list(streams) == list(NOISE_STREAMS) and len(streams) == len(NOISE_STREAMS) and "pixel" in streams
    for name in reversed(NOISE_STREAMS):
        expected = np.random.default_rng(children[NOISE_STREAMS.index(name)]).standard_normal(5)
        np.testing.assert_array_equal(streams[name].standard_normal(5), expected)
    assert streams["pixel"] is streams["pixel"]
    with pytest.raises(KeyError):
        streams["nope"]
    assert "nope" not in streams


@pytest.mark.parametrize("max_depth", [None, 5.0])
def test_sample_scenario_is_the_validated_scenario(max_depth: float | None) -> None:
    """The shortcut copy equals the scenario the full validation builds, field by field."""
    base = load_scenario(PROBLEMS / "square-general.toml")
    base = base.with_changes(simulation=replace(base.simulation, max_depth=max_depth))
    sweep = Sweep(base, ("ibvs-current",), DISTRIBUTION, samples=4, seed=1)
    for index in range(4):
        sample = sweep.sample(index)
        theirs = base.with_changes(initial_pose=sample.initial_pose, noise=DISTRIBUTION.noise(base, sample.noise_seed))
        for ours in (sample_scenario(base, DISTRIBUTION, sample), sample_scenario(base, DISTRIBUTION, sample,
                                                                                  validate=True)):
            assert isinstance(ours, Scenario) and ours is not base
            for name in ("initial_pose", "desired_pose", "target_points"):
                np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))
            assert ours.noise == theirs.noise and ours.simulation == theirs.simulation
            assert not np.array_equal(ours.initial_pose, base.initial_pose)
