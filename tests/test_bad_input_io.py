"""Every bad input and every fault gets a clear answer: typed checks, controller specs, run files
that must stay a pair, and the command line when the output, the scenario files or the user
(Ctrl-C) get in the way. Each case asserts the kind of answer: a typed mpcvs error naming the
field or the file, or an exit status with one line on stderr."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import mpcvs  # noqa: E402
import mpcvs.cli as cli  # noqa: E402
import mpcvs.cli_common as cli_common  # noqa: E402
from mpcvs.controller import Command, Controller  # noqa: E402
from mpcvs.errors import ConfigurationError, MpcvsError  # noqa: E402
from mpcvs.mpc import MpcWeights, Nmpc, QpMpc  # noqa: E402
from mpcvs.mpc.qp import qp_backends  # noqa: E402
from mpcvs.names import Entry  # noqa: E402
from mpcvs.registry import CONTROLLERS, make_controller, parse_spec  # noqa: E402
from mpcvs.sim.run import Run, file_mode  # noqa: E402
from mpcvs.validation import (check_bool, check_choice, check_integer, check_number,  # noqa: E402
                              check_optional_integer, check_optional_positive, check_string)

qp_backends()  # imports qpsolvers once, at collection, so that each case stays fast

REPOSITORY = Path(__file__).resolve().parents[1]
SCENARIO = REPOSITORY / "problems" / "square-general.toml"


# --------------------------------------------------------------------------- helpers

def _one_line(capsys: pytest.CaptureFixture[str], prefix: str) -> str:
    """The single stderr line of a command that stopped (no traceback)."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(prefix), err
    assert "Traceback" not in err
    return lines[0]


def _leftovers(folder: Path) -> list[str]:
    """Hidden (temporary, backup, probe) files left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def scenario() -> mpcvs.Scenario:
    return mpcvs.load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def short_runs(scenario: mpcvs.Scenario) -> tuple[Run, Run]:
    """Two short real runs (0.5 s and 0.3 s) of different lengths."""
    return (mpcvs.simulate(scenario, mpcvs.IBVS(), duration=0.5),
            mpcvs.simulate(scenario, mpcvs.PBVS(), duration=0.3))


@pytest.fixture
def saved(tmp_path: Path, short_runs: tuple[Run, Run]) -> Path:
    """The stem of a saved run (``tmp_path / "run"``)."""
    short_runs[0].save(tmp_path / "run")
    return tmp_path / "run"


# --------------------------------------------------------------------------- validation

@pytest.mark.parametrize(("check", "value", "reason"), [
    (lambda v: check_integer("n", v), True, "must be an integer"),
    (lambda v: check_integer("n", v), 2.0, "must be an integer"),
    (lambda v: check_integer("n", v), "3", "must be an integer"),
    (lambda v: check_integer("n", v, minimum=1), 0, "must be an integer >= 1"),
    (lambda v: check_integer("n", v, 1, 5), 6, "must be an integer in [1, 5]"),
    (lambda v: check_optional_integer("n", v, minimum=1), False, "must be None or an integer >= 1"),
    (lambda v: check_number("n", v), False, "must be a finite number"),
    (lambda v: check_number("n", v), "0.5", "must be a finite number"),
    (lambda v: check_number("n", v), math.nan, "must be a finite number"),
    (lambda v: check_number("n", v), math.inf, "must be a finite number"),
    (lambda v: check_number("n", v, allow_inf=True), math.nan, "must be a number"),
    (lambda v: check_number("n", v, positive=True), 0.0, "must be a finite number > 0"),
    (lambda v: check_number("n", v, minimum=0, maximum=1), 1.5, "must be a finite number in [0, 1]"),
    (lambda v: check_optional_positive("n", v), math.nan, "must be a finite number > 0 or None"),
    (lambda v: check_optional_positive("n", v), -1.0, "must be a finite number > 0 or None"),
    (lambda v: check_optional_positive("n", v), math.inf, "must be a finite number > 0 or None"),
    (lambda v: check_bool("n", v), "no", "must be true or false"),
    (lambda v: check_bool("n", v), 1, "must be true or false"),
    (lambda v: check_choice("n", v, (1, 2)), True, "must be one of 1, 2"),
    (lambda v: check_choice("n", v, ("a", "b")), "c", "must be one of 'a', 'b'"),
    (lambda v: check_string("n", v), "  ", "must be a non-empty string"),
])
def test_a_check_refuses_with_field_value_and_reason(check, value, reason) -> None:
    with pytest.raises(ConfigurationError) as info:
        check(value)
    assert str(info.value) == f"n = {value!r}: {reason}"


@pytest.mark.parametrize(("check", "value", "expected"), [
    (lambda v: check_integer("n", v, minimum=1), np.int64(3), 3),
    (lambda v: check_number("n", v, positive=True), np.float32(0.5), np.float32(0.5)),
    (lambda v: check_number("n", v, allow_inf=True), math.inf, math.inf),
    (lambda v: check_optional_positive("n", v, allow_inf=True), math.inf, math.inf),
    (lambda v: check_optional_positive("n", v), None, None),
    (lambda v: check_bool("n", v), np.bool_(True), True),
    (lambda v: check_choice("n", v, ("a", "b")), "b", "b"),
])
def test_a_check_accepts_and_returns_the_value(check, value, expected) -> None:
    assert check(value) == expected


# --------------------------------------------------------------------------- constructors

@pytest.mark.parametrize(("cls", "kwargs", "field"), [
    (QpMpc, {"horizon": True}, "horizon"),
    (QpMpc, {"horizon": 0}, "horizon"),
    (QpMpc, {"horizon": 10.0}, "horizon"),
    (QpMpc, {"polishing": "no"}, "polishing"),
    (QpMpc, {"frozen": 1}, "frozen"),
    (QpMpc, {"backend": "gpu"}, "backend"),
    (QpMpc, {"max_iterations": 0}, "max_iterations"),
    (QpMpc, {"max_iterations": True}, "max_iterations"),
    (QpMpc, {"tolerance": math.nan}, "tolerance"),
    (QpMpc, {"tolerance": "1e-3"}, "tolerance"),
    (QpMpc, {"time_limit": math.nan}, "time_limit"),
    (QpMpc, {"time_limit": 0.0}, "time_limit"),
    (QpMpc, {"control_horizon": 11}, "control_horizon"),
    (QpMpc, {"control_horizon": True}, "control_horizon"),
    (QpMpc, {"solver": "gurobi"}, "solver"),
    (QpMpc, {"model": "linear"}, "model"),
    (QpMpc, {"model": 3}, "model"),
    (QpMpc, {"interaction": "average"}, "interaction"),
    (QpMpc, {"depth": "true"}, "depth"),
    (QpMpc, {"weights": {"feature": 1.0}}, "weights"),
    (Nmpc, {"codegen": "maybe"}, "codegen"),
    (Nmpc, {"backend": "gpu"}, "backend"),
    (Nmpc, {"horizon": True}, "horizon"),
    (Nmpc, {"tolerance": math.nan}, "tolerance"),
    (Nmpc, {"time_limit": math.nan}, "time_limit"),
    (Nmpc, {"max_iterations": -1}, "max_iterations"),
    (Nmpc, {"max_iterations": 1.5}, "max_iterations"),
    (Nmpc, {"solver": "snopt"}, "solver"),
    (Nmpc, {"solver": "rti"}, "solver"),
    (Nmpc, {"gain": 0.0}, "gain"),
    (QpMpc, {"gain": math.inf}, "gain"),
    (QpMpc, {"iterations": 0}, "iterations"),
    (QpMpc, {"step_tolerance": -1.0}, "step_tolerance"),
    (Nmpc, {"initial_guess": "ibvs"}, "initial_guess"),
    (Nmpc, {"name": 3}, "name"),
])
def test_a_bad_constructor_argument_is_refused_at_construction(cls, kwargs, field) -> None:
    with pytest.raises(ConfigurationError, match=rf"^{field} = "):
        cls(**kwargs)


@pytest.mark.parametrize(("kwargs", "field"), [({"feature": True}, "weights.feature"),
                                               ({"reference": "yes"}, "weights.reference"),
                                               ({"motion": -1.0}, "weights.motion"),
                                               ({"reference_gain": 0.0}, "weights.reference_gain")])
def test_a_bad_weight_is_refused_with_its_name(kwargs, field) -> None:
    with pytest.raises(ConfigurationError, match=rf"^{field} = "):
        MpcWeights(**kwargs)


def test_good_constructor_arguments_are_kept() -> None:
    qp = QpMpc(horizon=np.int64(5), control_horizon=2, polishing=True, time_limit=0.5, backend="casadi")
    assert (qp.horizon, qp.control_horizon, qp.polishing, qp.time_limit, qp.backend) == (5, 2, True, 0.5, "casadi")
    nmpc = Nmpc(solver="fatrop", codegen=False, time_limit=None, gain=np.float64(2.0))
    assert (nmpc.solver, nmpc.codegen, nmpc.time_limit, nmpc.gain) == ("fatrop", False, None, 2.0)
    sqp = QpMpc(model="global", iterations=5)
    local = QpMpc(model="local", iterations=5)  # the frozen local model is linear: one QP solves it
    assert (sqp.iterations, local.iterations) == (5, 1)


# --------------------------------------------------------------------------- controller specs

@pytest.mark.parametrize(("spec", "words"), [
    ("qp-mpc:horizon=5,horizon=6", ["key 'horizon' is given twice"]),
    ("ibvs-mean:gain=0.5, gain=0.8", ["key 'gain' is given twice"]),
    ("qp-mpc:horizon=true", ["horizon = True", "integer"]),
    ("qp-mpc:horizon=5.0", ["horizon = 5.0", "integer"]),
    ("qp-mpc:polishing=yes", ["polishing = 'yes'", "true or false"]),
    ("qp-mpc:polishing=True", ["polishing = 'True'", "true or false"]),
    ("qp-mpc:polishing=1", ["polishing = 1", "true or false"]),
    ("nmpc-ipopt:codegen=maybe", ["codegen = 'maybe'"]),
    ("qp-mpc:backend=gpu", ["backend = 'gpu'", "'casadi'"]),
    ("nmpc-rti:backend=gpu", ["backend = 'gpu'"]),
    ("qp-mpc:tolerance=nan", ["tolerance = nan", "finite"]),
    ("nmpc-ipopt:tolerance=nan", ["tolerance = nan"]),
    ("qp-mpc:time_limit=nan", ["time_limit = nan"]),
    ("qp-mpc:time_limit=inf", ["time_limit = inf"]),
    ("qp-mpc:max_iterations=0", ["max_iterations = 0"]),
    ("qp-mpc:feature=true", ["weights.feature = True"]),
    ("qp-mpc:slack=nan", ["weights.slack = nan"]),
    ("qp-mpc:linear=-1", ["weights.linear = -1"]),
    ("qp-mpc:horizon", ["expected key=value"]),
    ("qp-mpc:=3", ["expected key=value"]),
    ("qp-mpc:max iterations=3", ["'max iterations' is not a keyword name"]),
    (":horizon=3", ["no controller name"]),
    ("ibvs-mean:gian=2", ["gian"]),
])
def test_a_bad_spec_is_a_configuration_error_naming_the_spec_and_field(spec, words) -> None:
    with pytest.raises(ConfigurationError) as info:
        make_controller(spec)
    message = str(info.value)
    assert f"controller = {spec!r}" in message
    for word in words:
        assert word in message


@pytest.mark.parametrize(("text", "value"), [
    ("true", True), ("false", False), ("none", None), ("inf", math.inf), ("-inf", -math.inf),
    ("10", 10), ("-3", -3), ("0.8", 0.8), ("1e-3", 1e-3), (".5", 0.5),
    ("True", "True"), ("yes", "yes"), ("1_000", "1_000"), ("0x10", "0x10"), ("null", "null"),
])
def test_spec_values_parse_strictly(text, value) -> None:
    _, kwargs = parse_spec(f"ibvs-mean:x={text}")
    assert kwargs["x"] == value and type(kwargs["x"]) is type(value)


def test_spec_nan_is_a_float_for_the_constructor_to_refuse() -> None:
    assert math.isnan(parse_spec("qp-mpc:tolerance=nan")[1]["tolerance"])


def test_a_good_spec_keeps_its_values() -> None:
    controller = make_controller("qp-mpc:horizon=4,polishing=true,time_limit=none,feature=2")
    assert (controller.horizon, controller.polishing, controller.time_limit) == (4, True, None)
    assert controller.weights.feature == 2 and controller.name == "qp-mpc:horizon=4,polishing=true,time_limit=none,feature=2"


# --------------------------------------------------------------------------- run files

def test_saved_pair_records_the_digest_rows_and_fields(saved: Path) -> None:
    document = json.loads(saved.with_suffix(".json").read_text())
    data = saved.with_suffix(".npz").read_bytes()
    record = document["npz"]
    assert record["sha256"] == hashlib.sha256(data).hexdigest() and record["bytes"] == len(data)
    assert record["rows"] == len(Run.load(saved)) and record["fields"] == list(Run.load(saved).fields)
    assert _leftovers(saved.parent) == []


@pytest.mark.parametrize("damage", ["half", "empty", "garbage", "one_byte_less"])
def test_a_truncated_or_corrupt_npz_names_the_file(saved: Path, damage: str) -> None:
    npz = saved.with_suffix(".npz")
    data = npz.read_bytes()
    npz.write_bytes({"half": data[: len(data) // 2], "empty": b"", "garbage": b"not a zip archive" * 10,
                     "one_byte_less": data[:-1]}[damage])
    with pytest.raises(MpcvsError, match=r"run\.npz is truncated or corrupt"):
        Run.load(saved)


def test_arrays_from_another_save_are_detected(tmp_path: Path, short_runs: tuple[Run, Run]) -> None:
    short_runs[0].save(tmp_path / "a")
    short_runs[1].save(tmp_path / "b")
    shutil.copyfile(tmp_path / "b.npz", tmp_path / "a.npz")  # new arrays, old metadata
    with pytest.raises(MpcvsError, match=r"run files .*a\.npz and .*a\.json do not belong together"):
        Run.load(tmp_path / "a")


def test_a_resave_of_changed_arrays_with_the_old_json_is_detected(saved: Path, short_runs: tuple[Run, Run]) -> None:
    old_json = saved.with_suffix(".json").read_bytes()
    short_runs[0].arrays["pixel_error"][0] += 1.0
    try:
        short_runs[0].save(saved)
    finally:
        short_runs[0].arrays["pixel_error"][0] -= 1.0
    saved.with_suffix(".json").write_bytes(old_json)
    with pytest.raises(MpcvsError, match="do not belong together"):
        Run.load(saved)


@pytest.mark.parametrize(("content", "words"), [
    (b"{not json", ["run.json is not JSON"]),
    (b"", ["run.json is not JSON"]),
    (b"\xff\xfe{}", ["run.json is not UTF-8"]),
    (b"[1, 2]", ["run.json has no 'meta' table"]),
    (b'{"metrics": {}}', ["run.json has no 'meta' table"]),
])
def test_a_json_that_is_not_a_run_record_names_the_file(saved: Path, content: bytes, words: list[str]) -> None:
    saved.with_suffix(".json").write_bytes(content)
    with pytest.raises(MpcvsError) as info:
        Run.load(saved)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("missing", [".npz", ".json"])
def test_a_missing_half_of_the_pair_names_the_file(saved: Path, missing: str) -> None:
    saved.with_suffix(missing).unlink()
    with pytest.raises(MpcvsError, match=rf"cannot load run .*run{missing}"):
        Run.load(saved)


def _rewrite_arrays(stem: Path, change) -> None:
    """Rewrite the npz with ``change(arrays)`` and record its digest, so only the change is wrong."""
    with np.load(stem.with_suffix(".npz")) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(stem.with_suffix(".npz"), **arrays)
    document = json.loads(stem.with_suffix(".json").read_text())
    document["npz"]["sha256"] = hashlib.sha256(stem.with_suffix(".npz").read_bytes()).hexdigest()
    stem.with_suffix(".json").write_text(json.dumps(document))


@pytest.mark.parametrize(("change", "words"), [
    (lambda a: a.update(twist=a["twist"][:-2]), ["different lengths", "twist"]),
    (lambda a: a.update(time=a["time"][:1]), ["different lengths"]),
    (lambda a: a.pop("status"), ["lacks the fields", "status"]),
    (lambda a: a.update({k: v[:-1] for k, v in a.items()}), ["records", "rows"]),
])
def test_arrays_of_different_lengths_or_missing_fields_are_refused(saved: Path, change, words) -> None:
    _rewrite_arrays(saved, change)
    with pytest.raises(MpcvsError) as info:
        Run.load(saved)
    for word in words:
        assert word in str(info.value)


def test_a_run_whose_arrays_differ_in_length_is_not_saved(tmp_path: Path, short_runs: tuple[Run, Run]) -> None:
    run = Run({k: v.copy() for k, v in short_runs[0].arrays.items()}, dict(short_runs[0].meta))
    run.arrays["twist"] = run.arrays["twist"][:-1]
    with pytest.raises(MpcvsError, match="different lengths"):
        run.save(tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


_FAULTS = [("replace", 1), ("replace", 2), ("link", 1), ("fsync", 1), ("fsync", 2), ("chmod", 1), ("chmod", 2)]


@pytest.mark.parametrize("exception", [KeyboardInterrupt, OSError])
@pytest.mark.parametrize(("function", "call"), _FAULTS)
def test_an_interrupted_save_leaves_the_old_pair_and_no_temporary(saved: Path, short_runs: tuple[Run, Run],
                                                                  monkeypatch: pytest.MonkeyPatch,
                                                                  function: str, call: int, exception) -> None:
    before = saved.with_suffix(".npz").read_bytes(), saved.with_suffix(".json").read_bytes()
    original = getattr(os, function)
    calls = []

    def faulty(*args, **kwargs):
        calls.append(args)
        if len(calls) == call:
            raise exception("injected")
        return original(*args, **kwargs)

    monkeypatch.setattr(os, function, faulty)
    if function == "link" and exception is OSError:  # no hard links here: the old npz is copied instead
        short_runs[1].save(saved)
        monkeypatch.undo()
        assert len(Run.load(saved)) == len(short_runs[1]) and _leftovers(saved.parent) == []
        return
    with pytest.raises(exception):
        short_runs[1].save(saved)  # the other run: different arrays and metadata
    monkeypatch.undo()
    assert (saved.with_suffix(".npz").read_bytes(), saved.with_suffix(".json").read_bytes()) == before
    assert _leftovers(saved.parent) == []
    assert len(Run.load(saved)) == len(short_runs[0])


@pytest.mark.parametrize(("function", "call"), [("replace", 1), ("replace", 2), ("fsync", 2)])
def test_an_interrupted_first_save_leaves_nothing(tmp_path: Path, short_runs: tuple[Run, Run],
                                                  monkeypatch: pytest.MonkeyPatch, function: str, call: int) -> None:
    original = getattr(os, function)
    calls = []

    def faulty(*args, **kwargs):
        calls.append(args)
        if len(calls) == call:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(os, function, faulty)
    with pytest.raises(KeyboardInterrupt):
        short_runs[0].save(tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_a_save_after_an_interrupted_one_writes_the_new_pair(saved: Path, short_runs: tuple[Run, Run],
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    original, calls = os.replace, []

    def faulty(*args):
        calls.append(args)
        if len(calls) == 2:  # between the two renames
            raise KeyboardInterrupt
        return original(*args)

    monkeypatch.setattr(os, "replace", faulty)
    with pytest.raises(KeyboardInterrupt):
        short_runs[1].save(saved)
    monkeypatch.undo()
    short_runs[1].save(saved)
    assert len(Run.load(saved)) == len(short_runs[1])


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_run_files_get_the_umask_permissions(tmp_path: Path, short_runs: tuple[Run, Run], umask: int,
                                             mode: int) -> None:
    previous = os.umask(umask)
    try:
        assert file_mode() == mode
        npz, js = short_runs[0].save(tmp_path / "run")
        mpcvs.sim.run.write_atomic(tmp_path / "other.txt", lambda f: f.write("x"), mode="w")
    finally:
        os.umask(previous)
    for path in (npz, js, tmp_path / "other.txt"):
        assert path.stat().st_mode & 0o777 == mode, path


# --------------------------------------------------------------------------- growing runs

def test_ensure_grows_geometrically_and_keeps_the_rows() -> None:
    run = Run.allocate(4, 3, {})
    rec = run.arrays
    capacities = []
    for k in range(1000):
        run.ensure(k + 1)
        rec["time"][k] = k
        rec["status"][k] = "ok"
        if not capacities or capacities[-1] != run.capacity:
            capacities.append(run.capacity)
    assert len(capacities) <= 10  # 4, 16, 32, ... 1024: O(log K) reallocations
    assert all(b >= 2 * a for a, b in zip(capacities[1:], capacities[2:]))
    assert run.arrays is rec  # a reference to the dict stays valid
    np.testing.assert_array_equal(run.time[:1000], np.arange(1000))
    assert np.isnan(run.cond[1000:]).all() and (run.status[1000:] == "").all() and (run.status[:1000] == "ok").all()
    run.truncate(1000)
    assert len(run) == 1000 and {len(a) for a in run.arrays.values()} == {1000}


def test_ensure_within_capacity_does_not_reallocate() -> None:
    run = Run.allocate(8, 2, {})
    time = run.time
    run.ensure(8)
    assert run.time is time


@pytest.mark.parametrize(("call", "field"), [
    (lambda: Run.allocate(-1, 4, {}), "capacity"),
    (lambda: Run.allocate(4.0, 4, {}), "capacity"),
    (lambda: Run.allocate(4, 0, {}), "n_points"),
    (lambda: Run.allocate(4, 4, {}).ensure(True), "rows"),
    (lambda: Run.allocate(4, 4, {}).truncate(-1), "steps"),
])
def test_run_sizes_are_checked(call, field) -> None:
    with pytest.raises(ConfigurationError, match=rf"^{field} = "):
        call()


# --------------------------------------------------------------------------- the command line

@pytest.fixture
def quick(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """``cli.simulate`` limited to 0.2 s runs; returns the names of the controllers simulated."""
    real, names = mpcvs.simulate, []

    def simulate(scenario, controller, *, duration=None):
        names.append(controller.name)
        return real(scenario, controller, duration=0.2)

    monkeypatch.setattr(cli, "simulate", simulate)
    return names


def _run_args(out: Path, *specs: str) -> list[str]:
    return ["run", str(SCENARIO), *[a for s in specs for a in ("-c", s)], "--out", str(out), "--no-figures"]


@pytest.mark.parametrize("where", ["a_file", "under_a_file"])
def test_an_output_that_cannot_be_created_fails_before_simulating(tmp_path: Path, quick: list[str],
                                                                   capsys: pytest.CaptureFixture[str],
                                                                   where: str) -> None:
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" if where == "a_file" else tmp_path / "file" / "sub"
    assert cli.main(_run_args(out, "ibvs-current")) == 2
    line = _one_line(capsys, "mpcvs: error: output folder")
    assert str(out) in line and "cannot be created or written" in line
    assert quick == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_output_fails_before_simulating(tmp_path: Path, quick: list[str],
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        assert cli.main(_run_args(out, "ibvs-current")) == 2
    finally:
        out.chmod(0o700)
    assert "cannot be created or written" in _one_line(capsys, "mpcvs: error: ")
    assert quick == [] and list(out.iterdir()) == []


def test_a_bad_third_spec_fails_before_any_run(tmp_path: Path, quick: list[str],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert cli.main(_run_args(out, "ibvs-current", "pbvs", "qp-mpc:polishing=no")) == 2
    assert "polishing = 'no'" in _one_line(capsys, "mpcvs: error: ")
    assert quick == [] and not out.exists()


def test_ctrl_c_stops_with_one_line_and_keeps_the_finished_runs(tmp_path: Path, quick: list[str],
                                                               monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    patched = cli.simulate

    def interrupted(scenario, controller, *, duration=None):
        if len(quick) == 2:
            raise KeyboardInterrupt
        return patched(scenario, controller, duration=duration)

    monkeypatch.setattr(cli, "simulate", interrupted)
    out = tmp_path / "out"
    specs = ("ibvs-current", "pbvs", "ibvs-mean", "ibvs-desired", "pbvs-cMo")
    assert cli.main(_run_args(out, *specs)) == 130
    assert _one_line(capsys, "mpcvs: interrupted: ") == f"mpcvs: interrupted: 2 of 5 runs saved under {out}"
    for spec in specs[:2]:
        assert Run.load(out / spec).meta["controller"] == spec
    assert not (out / "ibvs-mean.npz").exists()
    document = json.loads((out / "metrics.json").read_text())
    assert [r["file"] for r in document["runs"]] == list(specs[:2])
    assert _leftovers(out) == []


def test_ctrl_c_during_the_first_run_saves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(scenario, controller, *, duration=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "simulate", interrupted)
    out = tmp_path / "out"
    assert cli.main(_run_args(out, "ibvs-current", "pbvs")) == 130
    assert _one_line(capsys, "mpcvs: interrupted: ").endswith(f"0 of 2 runs saved under {out}")
    assert list(out.iterdir()) == []


class FailsAtReset(Controller):
    """A controller whose set-up raises ``exception``."""

    def __init__(self, exception: Exception, name: str = "fails"):
        self.exception, self.name = exception, name

    def reset(self, task):
        raise self.exception

    def step(self, observation):  # pragma: no cover - never reached
        return Command(twist=np.zeros(6))


@pytest.mark.parametrize(("exception", "status", "words"), [
    (MpcvsError("no solver plugin"), 2, ["controller 'fails'", "no solver plugin"]),
    (RuntimeError("bug"), 1, ["controller 'fails' failed", "RuntimeError: bug"]),
])
def test_a_controller_failing_at_reset_keeps_the_runs_already_saved(tmp_path: Path, quick: list[str],
                                                                    monkeypatch: pytest.MonkeyPatch,
                                                                    capsys: pytest.CaptureFixture[str],
                                                                    exception, status, words) -> None:
    monkeypatch.setitem(CONTROLLERS, "fails", Entry("fails", lambda **kw: FailsAtReset(exception, **kw),
                                                    "raises at reset"))
    out = tmp_path / "out"
    assert cli.main(_run_args(out, "ibvs-current", "pbvs", "fails", "ibvs-mean")) == status
    line = _one_line(capsys, "mpcvs: error: ")
    for word in [*words, f"2 of 4 runs saved under {out}"]:
        assert word in line
    assert [Run.load(out / s).name for s in ("ibvs-current", "pbvs")] == ["ibvs-current", "pbvs"]
    assert quick == ["ibvs-current", "pbvs", "fails"]  # stopped there: ibvs-mean not run
    assert [r["file"] for r in json.loads((out / "metrics.json").read_text())["runs"]] == ["ibvs-current", "pbvs"]


def test_a_scenario_file_that_is_not_utf8_is_one_error_line(tmp_path: Path, quick: list[str],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(SCENARIO.read_bytes() + '\n# caf\u00e9\n'.encode("latin-1"))
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys, "mpcvs: error: ")
    assert str(bad) in line and "not UTF-8" in line
    assert quick == []


@pytest.fixture
def broken_problems(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """A ./problems folder with one good and several broken scenario files; name -> expected words."""
    folder = tmp_path / "problems"
    folder.mkdir()
    shutil.copyfile(SCENARIO, folder / "good-copy.toml")
    (folder / "zz-latin1.toml").write_bytes(b"description = \"caf\xe9\"\n")
    (folder / "zz-not-toml.toml").write_text("[[[ this is not toml\n")
    (folder / "zz-invalid.toml").write_text(SCENARIO.read_text() + "\n[simulation]\nduraton = 5.0\n")
    (folder / "zz-directory.toml").mkdir()
    monkeypatch.chdir(tmp_path)
    return {"zz-latin1": "not UTF-8", "zz-not-toml": "not valid TOML", "zz-invalid": "simulation.duraton",
            "zz-directory": "cannot be read"}


RUN_BY_NAME = {"zz-directory": "unknown scenario"}  # a folder is not a scenario file


def test_list_shows_broken_scenario_files_with_the_reason(broken_problems: dict[str, str],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["list"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    for name, reason in broken_problems.items():
        line = next(line for line in lines if line.split()[:1] == [name])
        assert "(invalid:" in line and reason in line, line
    assert any(line.split()[:1] == ["good-copy"] and "(invalid" not in line for line in lines)
    assert any(line.split()[:1] == ["ibvs-current"] for line in lines)  # the controllers follow
    assert captured.err == ""


@pytest.mark.parametrize("name", ["zz-latin1", "zz-not-toml", "zz-invalid", "zz-directory"])
def test_running_a_broken_scenario_by_name_is_one_error_line(broken_problems: dict[str, str], name: str,
                                                            quick: list[str],
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", name, "--no-figures"]) == 2
    assert RUN_BY_NAME.get(name, broken_problems[name]) in _one_line(capsys, "mpcvs: error: ")
    assert quick == []


def test_ctrl_c_outside_the_runs_is_one_line(monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_common, "load_scenario", interrupted)
    assert cli.main(["run", str(SCENARIO)]) == 130
    assert _one_line(capsys, "mpcvs: interrupted") == "mpcvs: interrupted"
