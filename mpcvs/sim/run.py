"""The record of one simulated run: preallocated time series plus readable metadata.

A :class:`Run` holds one row per control step (``time[k]`` is the time of the k-th observation and
``twist[k]`` the command applied from ``time[k]`` to ``time[k+1]``; the last row's twist is zero).
It saves to ``<stem>.npz`` (the arrays) and ``<stem>.json`` (the metadata and metrics, readable),
each written to a temporary file first and renamed, so an interrupted write never leaves a
truncated file behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MpcvsError

__all__ = ["Run", "write_atomic", "jsonable"]

_STATUS_WIDTH = 24


def _fields(n_points: int, n_controls: int = 6) -> dict[str, tuple[tuple[int, ...], Any]]:
    return {
        "time": ((), float),
        "wMc": ((4, 4), float),
        "pixels": ((n_points, 2), float),
        "depths": ((n_points,), float),
        "error": ((2 * n_points,), float),
        "pixel_error": ((), float),
        "twist": ((6,), float),
        "control": ((n_controls,), float),
        "saturated": ((), bool),
        "cond": ((), float),
        "compute_time": ((), float),
        "solve_time": ((), float),
        "iterations": ((), np.int64),
        "status": ((), f"<U{_STATUS_WIDTH}"),
        "fallback": ((), f"<U{_STATUS_WIDTH}"),
    }


def write_atomic(path: Path, write: Any, mode: str = "wb") -> None:
    """Write a file through ``write(file_object)`` into a temporary file, then rename it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class Run:
    """Time series and metadata of a simulated run.

    Attributes
    ----------
    time : (K,) seconds
    wMc : (K, 4, 4) camera pose in the world (object) frame
    pixels : (K, N, 2) true (noise-free) image points
    depths : (K, N) true depths of the points
    error : (K, 2N) feature error s - s* in normalized coordinates (true camera, no noise)
    pixel_error : (K,) largest distance (px) of a feature from its desired position
    twist : (K, 6) camera twist applied after each observation (after the plant's saturation)
    control : (K, n) the controller's command, in the plant's control space
    saturated : (K,) whether the plant's drive saturated the command
    cond : (K,) condition number of the controller's interaction matrix (NaN if it has none)
    compute_time : (K,) seconds spent in ``controller.step``
    solve_time, iterations : (K,) solver time (s) and iterations reported by the controller
    status, fallback : (K,) strings reported by the controller
    meta : dict
        Scenario, controller and settings, outcome, camera and goal, and ``step_messages``
        (step index -> what the controller said about a non-ok step), all JSON-serializable.
    """

    def __init__(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]):
        self._arrays = arrays
        self.meta = meta

    @classmethod
    def allocate(cls, capacity: int, n_points: int, meta: dict[str, Any], n_controls: int = 6) -> "Run":
        arrays = {name: np.zeros((capacity, *shape), dtype=dtype)
                  for name, (shape, dtype) in _fields(n_points, n_controls).items()}
        arrays["cond"][:] = np.nan
        return cls(arrays, meta)

    def grow(self, rows: int) -> None:
        """Enlarge every array to ``rows`` rows (new rows zero, ``cond`` NaN)."""
        for name, arr in self._arrays.items():
            if arr.shape[0] < rows:
                bigger = np.zeros((rows, *arr.shape[1:]), dtype=arr.dtype)
                if name == "cond":
                    bigger[:] = np.nan
                bigger[: arr.shape[0]] = arr
                self._arrays[name] = bigger

    def truncate(self, steps: int) -> None:
        """Keep the first ``steps`` rows."""
        self._arrays = {k: v[:steps].copy() for k, v in self._arrays.items()}

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("_arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(f"Run has no field {name!r}")

    def __len__(self) -> int:
        return int(self._arrays["time"].shape[0])

    def __repr__(self) -> str:
        return (f"Run({self.meta.get('controller')!r} on {self.meta.get('scenario')!r}: "
                f"{self.meta.get('outcome')}, {len(self)} steps)")

    @property
    def fields(self) -> tuple[str, ...]:
        return tuple(self._arrays)

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by field name (the harness writes rows through this)."""
        return self._arrays

    @property
    def name(self) -> str:
        return str(self.meta.get("controller", "run"))

    @property
    def outcome(self) -> str:
        return str(self.meta.get("outcome", ""))

    @property
    def converged(self) -> bool:
        return self.outcome == "converged"

    @property
    def camera_positions(self) -> np.ndarray:
        """(K, 3) camera positions in the world (object) frame."""
        return self.wMc[:, :3, 3]

    def columns(self) -> dict[str, np.ndarray]:
        """Flat per-step columns (scalars and twist components), for tables and DataFrames."""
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
        """The per-step columns as a ``pandas.DataFrame`` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise MpcvsError("Run.to_pandas needs pandas: pip install pandas") from exc
        return pd.DataFrame(self.columns())

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` and ``<path>.json`` atomically; returns both paths."""
        from .metrics import compute_metrics

        stem = Path(path)
        stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
        npz, js = stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")
        document = {"meta": self.meta, "metrics": compute_metrics(self).as_dict(), "fields": list(self._arrays)}
        text = json.dumps(jsonable(document), indent=2, allow_nan=False)  # fails before anything is written
        write_atomic(npz, lambda f: np.savez_compressed(f, **self._arrays))
        write_atomic(js, lambda f: f.write(text), mode="w")
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> "Run":
        """Read a run written by :meth:`save` (give the stem or either file)."""
        stem = Path(path)
        stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
        npz, js = stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            document = json.loads(js.read_text(encoding="utf-8"))
            meta = document["meta"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise MpcvsError(f"cannot load run {stem}: {exc}") from None
        missing = set(_fields(arrays["pixels"].shape[1] if "pixels" in arrays else 0)) - set(arrays)
        if missing:
            raise MpcvsError(f"run {stem} lacks the fields {sorted(missing)}")
        return cls(arrays, meta)


def jsonable(value: Any) -> Any:
    """``value`` with arrays, tuples and NumPy scalars turned into JSON types.

    JSON has no infinity or NaN: they are stored as the strings ``"inf"``, ``"-inf"`` and ``"nan"``,
    which ``float()`` reads back.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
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
