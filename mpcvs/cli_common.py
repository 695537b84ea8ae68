"""What the ``mpcvs`` commands share: finding a scenario by name or path, loading it, and checking
an output folder before any work (:mod:`mpcvs.cli` and :mod:`mpcvs.cli_campaigns` both use them,
neither imports the other's)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import ConfigurationError, ScenarioError
from .sim import Scenario, load_scenario

__all__ = ["REPOSITORY_PROBLEMS", "find_scenario", "scenario_folders"]

REPOSITORY_PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def scenario_folders() -> list[Path]:
    """The folders searched for scenario names: ``./problems`` first, then the repository's.

    Returns
    -------
    list of Path
        The existing folders, each once.
    """
    folders: list[Path] = []
    for folder in (Path.cwd() / "problems", REPOSITORY_PROBLEMS):
        if folder.is_dir() and all(folder.resolve() != f.resolve() for f in folders):
            folders.append(folder)
    return folders


def find_scenario(spec: str, folders: Sequence[Path] | None = None) -> Path:
    """The scenario file named by ``spec``: a path to a ``.toml`` file, or a name in ``folders``.

    Parameters
    ----------
    spec : str
        A file path (kept as is when it ends in ``.toml`` or is an existing file, so that
        :func:`~mpcvs.sim.scenario.load_scenario` reports a missing one) or a scenario name.
    folders : sequence of Path, optional
        Where to look for ``<name>.toml``, in order (default :func:`scenario_folders`).

    Returns
    -------
    Path
        The scenario file.

    Raises
    ------
    ConfigurationError
        When ``spec`` is neither a file nor a known name.
    """
    path = Path(spec)
    if path.suffix == ".toml" or path.is_file():
        return path
    folders = scenario_folders() if folders is None else folders
    for folder in folders:
        candidate = folder / f"{spec}.toml"
        if candidate.is_file():
            return candidate
    names = sorted({p.stem for folder in folders if folder.is_dir() for p in folder.glob("*.toml")})
    where = ", ".join(str(f) for f in folders) or "no problems/ folder"
    raise ConfigurationError(f"unknown scenario {spec!r} (not a .toml file); available in {where}: "
                             f"{', '.join(names) or 'none'}")


def _check_output_folder(out: Path) -> None:
    """Create ``out`` and write (and remove) a probe file there, so that a folder that cannot be
    written fails before anything is simulated."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".mpcvs-probe-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigurationError(f"output folder {str(out)!r} cannot be created or written: {reason}") from None


def _load(path: Path) -> Scenario:
    """:func:`load_scenario`, with a file that is not UTF-8 reported as a :class:`ScenarioError`."""
    try:
        return load_scenario(path)
    except UnicodeDecodeError as exc:  # load_scenario lets it through (it catches OSError only)
        raise ScenarioError("<file>", str(path), f"is not UTF-8 text (byte {exc.start})", str(path)) from None


def _rate_line(gain: float, own_rate: Sequence[str]) -> str:
    """What a comparison says about its rates (:func:`mpcvs.registry.make_comparison`)."""
    line = f"every controller at gain {gain:g} 1/s"
    return line + (f", except at their own rate: {', '.join(own_rate)}" if own_rate else "")
