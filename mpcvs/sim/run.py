"""The record of one simulated run: growable time series plus readable metadata.

A :class:`Run` holds one row per control step (``time[k]`` is the time of the k-th observation and
``twist[k]`` the command applied from ``time[k]`` to ``time[k+1]``; the last row's twist is zero).
Beside the truth (``wMc``, ``cMo``, ``pixels``, ``depths``), it records every measurement the servo
received -- ``measured`` pixels (NaN where not ``visible``), ``time``, ``joints``, and the
``applied`` control and camera ``twist`` of the period before -- so a run can be replayed through a
fresh :class:`mpcvs.Servo` (:func:`mpcvs.sim.replay.replay`).
The arrays grow geometrically (:meth:`Run.ensure`), so a run takes memory in proportion to the
steps actually simulated, not to the time limit.

A run is saved as one unit of two files: ``<stem>.npz`` (the arrays) and ``<stem>.json`` (the
metadata and metrics, readable). Both are written to temporary files first; the JSON records the
SHA-256, the size, the field names and the row count of the npz; then the npz is renamed into
place, then the JSON. An exception at any point (a full disk, Ctrl-C) leaves the previous pair or
the new one, never a mix, and no temporary file; should the process die between the two renames,
:meth:`Run.load` sees that the digest does not match and says so instead of pairing new arrays
with old metadata. Files get the permissions of the user's umask.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import secrets
import shutil
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MpcvsError
from ..validation import check_integer

__all__ = ["Run", "write_atomic", "jsonable", "file_mode"]

_STATUS_WIDTH = 24


def _empty(name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """Empty rows of field ``name``: NaN ``cond`` and ``stability``, else zeroed memory (zeros, empty
    strings; ``np.zeros`` is a few times faster than ``np.full``)."""
    if name in ("cond", "stability"):
        return np.full(shape, np.nan, dtype=dtype)
    return np.zeros(shape, dtype=dtype)


def _fields(n_points: int, n_controls: int = 6, n_joints: int = 0) -> dict[str, tuple[tuple[int, ...], Any]]:
    return {**_base_fields(n_points, n_controls), **(_joint_fields(n_joints) if n_joints else {})}


def _joint_fields(n_joints: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """The fields of a run of a plant with joints (:class:`~mpcvs.world.plant.Plant`)."""
    return {"joints": ((n_joints,), float), "joint_velocity": ((n_joints,), float),
            "joint_limit_contact": ((n_joints,), bool), "velocity_clipped": ((), bool),
            "acceleration_clipped": ((), bool), "stability": ((), float)}


def _base_fields(n_points: int, n_controls: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    return {
        "time": ((), float),
        "wMc": ((4, 4), float),
        "cMo": ((4, 4), float),
        "pixels": ((n_points, 2), float),
        "depths": ((n_points,), float),
        "measured": ((n_points, 2), float),
        "visible": ((n_points,), bool),
        "error": ((2 * n_points,), float),
        "pixel_error": ((), float),
        "twist": ((6,), float),
        "control": ((n_controls,), float),
        "applied": ((n_controls,), float),
        "saturated": ((), bool),
        "cond": ((), float),
        "compute_time": ((), float),
        "solve_time": ((), float),
        "iterations": ((), np.int64),
        "status": ((), f"<U{_STATUS_WIDTH}"),
        "fallback": ((), f"<U{_STATUS_WIDTH}"),
    }


#: The dtype kinds an array of each declared dtype may be read back with.
_KINDS = {float: "f", bool: "b", np.int64: "iu"}


def _wrong_arrays(arrays: dict[str, np.ndarray]) -> list[str]:
    """What is wrong with the dtype and the shape of each field of a loaded run (its sizes read
    from ``pixels``, ``control`` and ``joints``)."""
    def width(name: str) -> int:
        a = arrays.get(name)
        return int(a.shape[1]) if a is not None and a.ndim >= 2 else 0

    n_points, n_controls, n_joints = width("pixels"), width("control"), width("joints")
    wrong = []
    for name, (shape, dtype) in _fields(max(n_points, 1), max(n_controls, 1), n_joints).items():
        if name not in arrays:
            continue
        a = arrays[name]
        kinds = _KINDS.get(dtype, "U")
        if a.dtype.kind not in kinds:
            expected = {"f": "float", "b": "bool", "iu": "integer", "U": "text"}[kinds]
            wrong.append(f"{name} has dtype {a.dtype}, not {expected}")
        elif a.ndim != 1 + len(shape) or tuple(a.shape[1:]) != shape:
            wrong.append(f"{name} has shape {a.shape} (expected (rows, {', '.join(map(str, shape))}))"
                         if shape else f"{name} has shape {a.shape} (expected (rows,))")
    return wrong


def file_mode() -> int:
    """The permissions a new file gets here.

    Returns
    -------
    int
        ``0o666`` less the process's umask.
    """
    mask = os.umask(0o022)  # reading the umask means setting it; put it back at once
    os.umask(mask)
    return 0o666 & ~mask


def _unlink(path: str | Path | None) -> None:
    if path is not None:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def _temporary(path: Path, write: Any, mode: str = "wb") -> str:
    """A temporary file beside ``path`` holding what ``write(file_object)`` wrote, synced to
    disk, with the umask's permissions (``mkstemp`` makes it 0600); removed on any exception."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, file_mode())
    except BaseException:
        _unlink(tmp)
        raise
    return tmp


def write_atomic(path: Path, write: Any, mode: str = "wb") -> None:
    """Write a file through ``write(file_object)`` into a temporary file, then rename it.

    Parameters
    ----------
    path : Path
        The file (its folder is created).
    write : callable
        Called with the open file object.
    mode : str, optional
        The mode the temporary file is opened with (``"wb"`` or ``"w"``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path, write, mode)
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise


def _backup(path: Path) -> Path | None:
    """A second name (hard link, else a copy) of an existing ``path``, to restore it from."""
    if not path.exists():
        return None
    backup = path.with_name(f".{path.name}.{secrets.token_hex(6)}.old")
    try:
        os.link(path, backup)
    except OSError:  # no hard links on this file system
        try:
            shutil.copy2(path, backup)
        except BaseException:
            _unlink(backup)
            raise
    return backup


def _stem_and_files(path: str | Path) -> tuple[Path, Path, Path]:
    stem = Path(path)
    stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
    return stem, stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")


class _Column:
    """A field of a :class:`Run`, read from its arrays: a class attribute, so that readers and
    IDEs see every field; a run without the field (a free camera's ``joints``) raises
    AttributeError."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, run: "Run | None", owner: type | None = None) -> Any:
        if run is None:
            return self
        try:
            return run.arrays[self.name]
        except KeyError:
            raise AttributeError(f"this run has no field {self.name!r} (its fields: {', '.join(run.fields)})") from None


class Run:
    """Time series and metadata of a simulated run.

    The fields below are attributes (:class:`_Column`); a field a user's own plant records
    (:meth:`~mpcvs.world.plant.Plant.recorded_fields`) is in :attr:`arrays`.

    Attributes
    ----------
    time : (K,) seconds
    wMc : (K, 4, 4) camera pose in the world (object) frame
    cMo : (K, 4, 4) true pose of the target in the camera frame
    pixels : (K, N, 2) true (noise-free) image points
    depths : (K, N) true depths of the points
    measured, visible : (K, N, 2), (K, N) the pixels the servo received (NaN where not visible)
        and their visibility
    error : (K, 2N) feature error s - s* in normalized coordinates (true camera, no noise)
    pixel_error : (K,) largest distance (px) of a feature from its desired position
    twist : (K, 6) camera twist applied after each observation (after the plant's saturation)
    control : (K, n) the controller's command, in the plant's control space
    applied : (K, n) the control the plant applied (after its drive's saturation)
    saturated : (K,) whether the plant's drive saturated the command
    cond : (K,) condition number of the controller's interaction matrix (NaN if it has none)
    joints, joint_velocity : (K, n) joint positions at each observation and the joint velocities
        applied after it (arm plants only, like the next four)
    joint_limit_contact : (K, n) which joints were stopped at a position limit during the step
    velocity_clipped, acceleration_clipped : (K,) whether the drive scaled the command into the
        speed box, or its change into the acceleration box
    stability : (K,) the stability measure the joint-space law reports (NaN otherwise)
    compute_time : (K,) seconds spent in ``controller.step``
    solve_time, iterations : (K,) solver time (s) and iterations reported by the controller
    status, fallback : (K,) strings reported by the controller
    joint_torque, joint_torque_peak, velocity_error, velocity_error_peak, position_error,
    joint_margin_min : (K, n) the physics of each period of a MuJoCo plant
        (:mod:`mpcvs.world.mujoco_plant`)
    meta : dict
        Scenario, controller and settings, outcome, camera and goal, and ``step_messages``
        (step index -> what the controller said about a non-ok step), all JSON-serializable.

    Parameters
    ----------
    arrays : dict of str to numpy.ndarray
        The fields, one row per step, all of the same length (see :meth:`allocate`).
    meta : dict
        The metadata (Attributes).
    """

    time = _Column()
    wMc = _Column()
    cMo = _Column()
    pixels = _Column()
    depths = _Column()
    measured = _Column()
    visible = _Column()
    error = _Column()
    pixel_error = _Column()
    twist = _Column()
    control = _Column()
    applied = _Column()
    saturated = _Column()
    cond = _Column()
    compute_time = _Column()
    solve_time = _Column()
    iterations = _Column()
    status = _Column()
    fallback = _Column()
    # a plant with joints
    joints = _Column()
    joint_velocity = _Column()
    joint_limit_contact = _Column()
    velocity_clipped = _Column()
    acceleration_clipped = _Column()
    stability = _Column()
    # the physics of a MuJoCo plant (mpcvs.world.mujoco_plant.MujocoPlant.PHYSICS_FIELDS)
    joint_torque = _Column()
    joint_torque_peak = _Column()
    velocity_error = _Column()
    velocity_error_peak = _Column()
    position_error = _Column()
    joint_margin_min = _Column()

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]):
        self._arrays = arrays
        self.meta = meta

    @classmethod
    def allocate(cls, capacity: int, n_points: int, meta: dict[str, Any], n_controls: int = 6,
                 n_joints: int = 0, extra: dict[str, tuple[tuple[int, ...], Any]] | None = None) -> "Run":
        """A run of ``capacity`` empty rows (zeros, NaN ``cond``).

        Start small and call :meth:`ensure` before writing each row; :meth:`truncate` keeps the
        rows written.

        Parameters
        ----------
        capacity, n_points : int
            Rows to allocate (>= 0) and the number of features N (>= 1).
        meta : dict
            The metadata.
        n_controls : int, optional
            The control components n (>= 1).
        n_joints : int, optional
            For an arm, its joints (0: none): the fields ``joints`` ... ``stability`` (Attributes).
        extra : dict, optional
            Fields a plant records (:meth:`~mpcvs.world.plant.Plant.recorded_fields`).

        Returns
        -------
        Run
            The empty run.
        """
        capacity = check_integer("capacity", capacity, minimum=0)
        n_points = check_integer("n_points", n_points, minimum=1)
        n_controls = check_integer("n_controls", n_controls, minimum=1)
        n_joints = check_integer("n_joints", n_joints, minimum=0)
        arrays = {name: _empty(name, (capacity, *shape), dtype)
                  for name, (shape, dtype) in {**_fields(n_points, n_controls, n_joints), **(extra or {})}.items()}
        return cls(arrays, meta)

    def ensure(self, rows: int) -> None:
        """Make room for at least ``rows`` rows, growing every array geometrically.

        At least doubling, so writing K rows one by one costs O(K) copies in all. The new rows are
        empty (zeros, NaN ``cond``); the existing ones are kept. The :attr:`arrays` dict is updated
        in place, so a reference to it stays valid (the arrays it holds are new ones: fetch them
        from the dict after this call).

        Parameters
        ----------
        rows : int
            The rows needed (>= 0).
        """
        rows = check_integer("rows", rows, minimum=0)
        capacity = len(self)
        if rows <= capacity:
            return
        size = max(rows, 2 * capacity, 16)
        for name, old in self._arrays.items():
            grown = _empty(name, (size, *old.shape[1:]), old.dtype)
            grown[:capacity] = old
            self._arrays[name] = grown

    @property
    def capacity(self) -> int:
        """Rows allocated (:meth:`ensure`); ``len(run)`` is the same number."""
        return len(self)

    def truncate(self, steps: int) -> None:
        """Keep the first ``steps`` rows (copies, so the spare capacity is released).

        Parameters
        ----------
        steps : int
            The rows to keep (>= 0).
        """
        steps = check_integer("steps", steps, minimum=0)
        self._arrays.update({k: v[:steps].copy() for k, v in self._arrays.items()})

    def __len__(self) -> int:
        return int(self._arrays["time"].shape[0])

    def __repr__(self) -> str:
        return (f"Run({self.meta.get('controller')!r} on {self.meta.get('scenario')!r}: "
                f"{self.meta.get('outcome')}, {len(self)} steps)")

    @property
    def fields(self) -> tuple[str, ...]:
        """The names of the run's fields."""
        return tuple(self._arrays)

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by field name (the harness writes rows through this)."""
        return self._arrays

    @property
    def name(self) -> str:
        """The controller's name (``meta["controller"]``; ``"run"`` when absent)."""
        return str(self.meta.get("controller", "run"))

    @property
    def outcome(self) -> str:
        """The run's outcome (``meta["outcome"]``: ``converged``, ``left_image``, ``time_limit`` ...)."""
        return str(self.meta.get("outcome", ""))

    @property
    def converged(self) -> bool:
        """Whether the outcome is ``converged``."""
        return self.outcome == "converged"

    @property
    def camera_positions(self) -> np.ndarray:
        """(K, 3) camera positions in the world (object) frame."""
        return self.wMc[:, :3, 3]

    def columns(self) -> dict[str, np.ndarray]:
        """Flat per-step columns, for tables and DataFrames.

        Returns
        -------
        dict of str to numpy.ndarray
            ``time``, ``vx`` ... ``wz`` (the twist), ``camera_x`` ... ``camera_z``, ``min_depth``
            and the scalar fields, each (K,).
        """
        cols: dict[str, np.ndarray] = {"time": self.time}
        for i, label in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
            cols[label] = self.twist[:, i]
        for i, label in enumerate(("x", "y", "z")):
            cols[f"camera_{label}"] = self.camera_positions[:, i]
        for name in ("pixel_error", "cond", "compute_time", "solve_time", "iterations", "status", "fallback"):
            cols[name] = self._arrays[name]
        cols["min_depth"] = self.depths.min(axis=1)
        return cols

    def to_pandas(self) -> Any:
        """The per-step columns as a ``pandas.DataFrame`` (needs pandas, else an MpcvsError).

        Returns
        -------
        pandas.DataFrame
            The columns of :meth:`columns`.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise MpcvsError("Run.to_pandas needs pandas: pip install pandas") from exc
        return pd.DataFrame(self.columns())

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` and ``<path>.json`` as one unit (module docstring).

        Parameters
        ----------
        path : str or Path
            The stem (a ``.npz`` or ``.json`` suffix is dropped).

        Returns
        -------
        tuple of Path
            ``(npz, json)``.

        Raises
        ------
        TypeError
            When the metadata holds something JSON cannot store (nothing is written then).
        OSError
            When the folder cannot be created or written (the previous files are kept).
        """
        stem, npz, js = _stem_and_files(path)
        rows = {name: int(a.shape[0]) for name, a in self._arrays.items()}
        if len(set(rows.values())) > 1:
            raise MpcvsError(f"run {stem}: the arrays have different lengths {rows}")
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **self._arrays)
        data = buffer.getvalue()
        document = {"meta": self.meta, "metrics": self.meta.get("metrics"), "fields": list(self._arrays),
                    "npz": {"file": npz.name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
                            "rows": len(self), "fields": list(self._arrays)}}
        text = json.dumps(jsonable(document), indent=2, allow_nan=False)  # fails before anything is written
        stem.parent.mkdir(parents=True, exist_ok=True)
        tmp_npz = tmp_js = backup = None
        swapped = done = False
        try:
            tmp_npz = _temporary(npz, lambda f: f.write(data))
            tmp_js = _temporary(js, lambda f: f.write(text.encode("utf-8")))
            backup = _backup(npz)
            os.replace(tmp_npz, npz)
            tmp_npz, swapped = None, True
            os.replace(tmp_js, js)
            tmp_js, done = None, True
        except BaseException:
            if swapped and not done:  # new arrays beside the old metadata: put the old arrays back
                if backup is not None:
                    os.replace(backup, npz)
                    backup = None
                else:
                    _unlink(npz)
            raise
        finally:
            for leftover in (tmp_npz, tmp_js, backup):
                _unlink(leftover)
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> "Run":
        """Read a run written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem or either file.

        Returns
        -------
        Run
            The run.

        Raises
        ------
        MpcvsError
            Naming the file: when one is missing or unreadable, the npz is truncated or corrupt,
            the JSON is not JSON or lacks the metadata, the arrays lack fields or differ in
            length, or the two files are not from the same save (the npz's SHA-256 is not the one
            the JSON records). Files saved before the digest was recorded load unchecked.
        """
        stem, npz, js = _stem_and_files(path)

        def fault(reason: str) -> MpcvsError:
            return MpcvsError(f"cannot load run {stem}: {reason}")

        try:
            text = js.read_text(encoding="utf-8")
            data = npz.read_bytes()
        except OSError as exc:
            raise fault(f"{exc.filename}: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise fault(f"{js} is not UTF-8 text") from None
        try:
            document = json.loads(text)
        except json.JSONDecodeError as exc:
            raise fault(f"{js} is not JSON ({exc})") from None
        if not isinstance(document, dict) or not isinstance(document.get("meta"), dict):
            raise fault(f"{js} has no 'meta' table")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as archive:
                if not isinstance(archive, np.lib.npyio.NpzFile):  # pragma: no cover - np.load returned an array
                    raise ValueError("not an npz archive")
                arrays = {k: archive[k] for k in archive.files}
        except (EOFError, zipfile.BadZipFile, zlib.error, ValueError, OSError, KeyError, AttributeError) as exc:
            raise fault(f"{npz} is truncated or corrupt ({type(exc).__name__}: {exc})") from None
        record = document.get("npz")
        if record is not None:
            if not isinstance(record, dict) or record.get("sha256") != hashlib.sha256(data).hexdigest():
                raise MpcvsError(f"run files {npz} and {js} do not belong together (the arrays are not "
                                 f"the ones the metadata was saved with)")
        missing = set(_fields(arrays["pixels"].shape[1] if "pixels" in arrays else 0)) - set(arrays)
        if missing:
            raise fault(f"{npz} lacks the fields {sorted(missing)}")
        wrong = _wrong_arrays(arrays)
        if wrong:
            raise fault(f"{npz} holds arrays of the wrong type or shape: {'; '.join(wrong)}")
        lengths = {name: int(a.shape[0]) if a.ndim else 0 for name, a in arrays.items()}
        if len(set(lengths.values())) > 1:
            raise fault(f"the arrays of {npz} have different lengths {lengths}")
        if record is not None and record.get("rows") not in (None, *lengths.values()):
            raise fault(f"{js} records {record.get('rows')} rows, {npz} holds {next(iter(lengths.values()))}")
        return cls(arrays, document["meta"])


def jsonable(value: Any) -> Any:
    """``value`` with arrays, tuples and NumPy scalars turned into JSON types.

    JSON has no infinity or NaN: they are stored as the strings ``"inf"``, ``"-inf"`` and ``"nan"``,
    which ``float()`` reads back.

    Parameters
    ----------
    value : object
        Dicts, lists, tuples, arrays, numbers, strings and None, nested (else a TypeError).

    Returns
    -------
    object
        The same structure in JSON types (dict keys as strings).
    """
    kind = type(value)
    if kind is float:  # the common leaves first, by exact type
        return value if math.isfinite(value) else ("inf" if value > 0 else "-inf" if value < 0 else "nan")
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biu" or (value.dtype.kind == "f" and np.isfinite(value).all()):
            return value.tolist()  # already JSON types: Python bools, ints and finite floats
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if np.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot store {type(value).__name__} in run metadata")
