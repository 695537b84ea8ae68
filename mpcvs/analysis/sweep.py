"""Monte Carlo sweeps: many controllers over many draws of one scenario, resumable, in parallel.

A :class:`Sweep` runs every controller (an *arm*) on every sample of a
:class:`~mpcvs.analysis.distribution.SweepDistribution` (common random numbers: the arms of a sample share its initial
pose and its noise seed). Everything that can be checked is checked before the results file is touched, so a corrected
rerun starts afresh: the executor's settings (``workers``, ``chunk_size`` >= 1), the distribution and the scenario (the
first sample's whole scenario is built), every controller (built and run for one period on that scenario, so a
controller that cannot serve it fails naming both) and an existing results file (readable, of the same sweep). Sample
``i`` is drawn from its own stream (it does not depend on how many are drawn), so the samples are drawn as their chunks
go out: a sweep of any size starts at once. (A later sample that cannot be drawn -- every try hides a feature, or the
calibration error draws an impossible camera -- then stops the sweep naming that sample, the rows so far kept; the
first sample shows a distribution that is wrong everywhere before anything is written.)

Execution (:func:`run_sweep`): in this process (``workers=1``), over a pool of local processes (``workers=None`` means
one per core), or on a Dask cluster (``scheduler="tcp://host:8786"`` or a ``distributed.Client``). Work goes out in
chunks of samples; each worker builds the scenario's controllers once and reuses them (and their solvers) for every
chunk it gets. A run depends only on its sample and its controller, so the table is the same bit for bit whatever the
executor and the number of workers (the wall-clock columns :data:`~mpcvs.analysis.campaign.TIMING_COLUMNS` excepted:
they measure the machine).

One sweep at a time per results file: a sweep holds an exclusive lock (``fcntl.flock``) on ``<file>.lock`` from before
it reads the file to its end, and a second sweep on the same file is refused. Pool workers ignore Ctrl-C: the parent,
interrupted, terminates them (the chunks they were running are lost, the stored rows kept); they end themselves when
their parent dies, even by SIGKILL (``PR_SET_PDEATHSIG`` on Linux, and a watchdog thread checking the parent's pid).

Results file (CSV): each finished chunk is appended as whole lines with one ``write`` on a file opened in append mode,
then synced, so a killed sweep leaves complete rows and at most one partial last line. The file's header and a
``<file>.json`` beside it, describing the sweep, are written first. Restarting the same sweep on the same file drops a
partial last line, skips the (sample, arm) pairs already there and appends the rest: the resulting table
(:func:`load_results`, sorted by sample and arm) is the one an uninterrupted sweep writes. Restarting a *different*
sweep on that file is refused, naming what differs; a file that is not a sweep's results (garbage, binary, other
columns) is refused naming it, untouched. Floats are written with Python's shortest round-trip repr and read back
exactly.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import ctypes
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import pickle
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np
from tqdm import tqdm

from ..compiled import fingerprint
from ..controller import Controller
from ..errors import ConfigurationError, MpcvsError
from ..registry import make_controller
from ..sim.harness import simulate
from ..sim.run import jsonable, write_atomic
from ..sim.scenario import Scenario
from ..validation import check_integer, check_optional_positive
from .campaign import RESULT_COLUMNS, TIMING_COLUMNS, run_row
from .distribution import Sample, SweepDistribution, draw_sample

__all__ = ["Sweep", "run_sweep", "load_results", "SAMPLE_COLUMNS", "SWEEP_COLUMNS", "deterministic_columns", "process_pool"]

#: The columns describing a sample and an arm, before the run's :data:`RESULT_COLUMNS`.
SAMPLE_COLUMNS: tuple[str, ...] = ("sample", "arm", "noise_seed", "tries", "dx", "dy", "dz", "droll_deg",
                                   "dpitch_deg", "dyaw_deg")
SWEEP_COLUMNS: tuple[str, ...] = SAMPLE_COLUMNS + tuple(c for c in RESULT_COLUMNS if c not in SAMPLE_COLUMNS)


def deterministic_columns(columns: Iterable[str]) -> list[str]:
    """``columns`` without the wall-clock ones (:data:`~mpcvs.analysis.campaign.TIMING_COLUMNS`), in order: what a
    reproducibility check compares.

    Parameters
    ----------
    columns : iterable of str

    Returns
    -------
    list of str
    """
    return [c for c in columns if c not in TIMING_COLUMNS]


@dataclass(frozen=True)
class Sweep:
    """A Monte Carlo sweep (module docstring).

    Attributes
    ----------
    scenario : Scenario
        The nominal problem; each sample replaces its initial pose and its noise.
    controllers : tuple of str
        Controller specs (:func:`mpcvs.registry.make_controller`), one arm each.
    distribution : SweepDistribution
    samples : int
        Number of samples (>= 1); every arm runs on each.
    seed : int
        Seed of the draws (>= 0).
    duration : float or None
        Time limit of every run (s); None keeps the scenario's.
    """

    scenario: Scenario
    controllers: tuple[str, ...]
    distribution: SweepDistribution = field(default_factory=SweepDistribution)
    samples: int = 100
    seed: int = 0
    duration: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario):
            raise ConfigurationError(f"scenario = {self.scenario!r}: must be a Scenario")
        if not isinstance(self.distribution, SweepDistribution):
            raise ConfigurationError(f"distribution = {self.distribution!r}: must be a SweepDistribution")
        specs = (self.controllers,) if isinstance(self.controllers, str) else tuple(self.controllers)
        if not specs:
            raise ConfigurationError("controllers = (): a sweep needs at least one controller spec")
        if not all(isinstance(c, str) for c in specs):
            raise ConfigurationError(f"controllers = {specs!r}: must be controller spec strings")
        repeated = sorted({c for c in specs if specs.count(c) > 1})
        if repeated:  # the summary groups the rows by controller: two arms of one spec would merge
            raise ConfigurationError(f"controllers = {specs!r}: {repeated[0]!r} is given twice")
        object.__setattr__(self, "controllers", specs)
        check_integer("samples", self.samples, minimum=1)
        check_integer("seed", self.seed, minimum=0)
        check_optional_positive("duration", self.duration)

    def describe(self) -> dict[str, Any]:
        """What identifies this sweep's table (stored beside the results, checked on resume).

        Returns
        -------
        dict
        """
        core = self.scenario.with_changes(source=None, description="", notes={}, controllers=("-",))
        digest = hashlib.sha256(repr(fingerprint(core)).encode()).hexdigest()
        return jsonable({"scenario": self.scenario.name, "scenario_sha256": digest,
                         "controllers": list(self.controllers), "distribution": self.distribution.settings(),
                         "samples": self.samples, "seed": self.seed, "duration": self.duration,
                         "columns": list(SWEEP_COLUMNS)})

    def sample(self, index: int) -> Sample:
        """Sample ``index`` (:func:`~mpcvs.analysis.distribution.draw_sample`), its controller camera checked.

        Parameters
        ----------
        index : int
            The sample (>= 0); its camera check is the one a visible pose can still fail (calibration error).

        Returns
        -------
        Sample
        """
        sample = draw_sample(self.scenario, self.distribution, self.seed, index)
        noise = self.distribution.noise(self.scenario, sample.noise_seed)
        if noise.focal_error or noise.principal_point_error:
            streams = noise.streams()
            try:
                self.scenario.camera.perturbed(streams["focal"], streams["principal_point"], noise.focal_error,
                                               noise.principal_point_error)
            except ConfigurationError as exc:
                raise ConfigurationError(f"distribution.focal_error = {noise.focal_error!r}: sample {sample.index} "
                                         f"draws an impossible camera ({exc}); use a smaller error") from None
        return sample

    def check(self) -> list[Controller]:
        """Every check that needs no run: the first sample's whole scenario (every check of :class:`Scenario`), then
        each controller built and run for one period on it (one that cannot serve it fails here, naming its spec).

        Returns
        -------
        list of Controller
            The built controllers, in arm order (this process reuses them).
        """
        first = sample_scenario(self.scenario, self.distribution, self.sample(0), validate=True)
        controllers = _controllers(self.controllers)
        for spec, controller in zip(self.controllers, controllers):
            try:
                simulate(first, controller, duration=first.simulation.dt, conditioning=False)
            except MpcvsError as exc:
                raise ConfigurationError(f"controller {spec!r} cannot serve scenario {self.scenario.name!r}: "
                                         f"{' '.join(str(exc).split())}") from None
        return controllers


def sample_scenario(scenario: Scenario, distribution: SweepDistribution, sample: Sample, *,
                    validate: bool = False) -> Scenario:
    """The scenario of one sample (:meth:`Sweep.sample`): the swept, validated scenario with the sample's pose and noise.

    The sample's fields were checked when it was drawn -- every feature in front of the camera plane and inside the
    image (:func:`~mpcvs.analysis.distribution.draw_sample`), its controller camera possible (:meth:`Sweep.sample`),
    its noise by :class:`~mpcvs.sim.settings.Noise` -- and nothing else of the structure changes, so the copy skips a
    second pass of every check of :class:`Scenario` (half a millisecond a sample). A scenario with a depth limit, which
    the draw does not check, is validated whole, and so is every one with ``validate=True`` (the first sample,
    :meth:`Sweep.check`)."""
    noise = distribution.noise(scenario, sample.noise_seed)
    if validate or scenario.simulation.max_depth is not None:
        return scenario.with_changes(initial_pose=sample.initial_pose, noise=noise)
    out = copy.copy(scenario)
    object.__setattr__(out, "initial_pose", np.array(sample.initial_pose, dtype=float))
    object.__setattr__(out, "noise", noise)
    return out


# ---------------------------------------------------------------------------------------- workers
_WORKER_CACHE: dict[tuple[str, ...], list[Controller]] = {}


def _controllers(specs: tuple[str, ...]) -> list[Controller]:
    """The arms' controllers, built once per process and reused (their solvers too)."""
    if specs not in _WORKER_CACHE:
        _WORKER_CACHE[specs] = [make_controller(spec) for spec in specs]
    return _WORKER_CACHE[specs]


class _QuietSpawnProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker that ignores Ctrl-C from its first instruction (the parent stops the pool): the disposition is
    set around the spawn and kept by the new interpreter, which would otherwise print a KeyboardInterrupt while it
    imports, before :func:`_watch_parent` runs."""

    def start(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return super().start()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            super().start()
        finally:
            signal.signal(signal.SIGINT, previous)


class _QuietSpawnContext(multiprocessing.context.SpawnContext):
    Process = _QuietSpawnProcess


def process_pool(n_workers: int, **options: Any) -> ProcessPoolExecutor:
    """The sweep's worker processes, spawned.

    A plain ``fork`` copies the parent's threads' locks without their threads -- BLAS, OpenMP or CasADi pools busy in
    the parent when it forks -- and a worker waiting on such a lock hangs forever (tests/test_processes.py); a fork
    server would be the workers' parent, which they watch (:func:`_watch_parent`). The workers import mpcvs afresh and
    load the compiled functions they need from the disk store (:func:`mpcvs.compiled.compiled`).

    Parameters
    ----------
    n_workers : int
    **options
        Keyword arguments of :class:`~concurrent.futures.ProcessPoolExecutor`.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
    """
    return ProcessPoolExecutor(max_workers=n_workers, mp_context=_QuietSpawnContext(), **options)


def run_chunk(scenario: Scenario, distribution: SweepDistribution, specs: tuple[str, ...],
              duration: float | None, jobs: Sequence[tuple[Sample, Sequence[int]]]) -> list[dict[str, Any]]:
    """Run the given arms on each sample of ``jobs``; one row (:data:`SWEEP_COLUMNS`) per run."""
    controllers = _controllers(tuple(specs))
    rows = []
    for sample, arms in jobs:
        run_scenario = sample_scenario(scenario, distribution, sample)
        head = {"sample": sample.index, "noise_seed": sample.noise_seed, "tries": sample.tries,
                **dict(zip(SAMPLE_COLUMNS[4:], sample.offset))}
        for arm in arms:
            row = run_row(simulate(run_scenario, controllers[arm], duration=duration, conditioning=False))
            rows.append({**head, "arm": arm, **row})
    return rows


#: Linux's ``prctl`` option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1


def _watch_parent(parent: int) -> None:
    """Pool worker initializer: ignore Ctrl-C (the parent stops the pool) and end when the parent
    ``parent`` dies (module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            threading.Event().wait(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="mpcvs-parent-watch", daemon=True).start()


def _run_pickled(args: bytes, chunk: bytes) -> list[dict[str, Any]]:
    """:func:`run_chunk` on pickled arguments (the Dask tasks)."""
    return run_chunk(*pickle.loads(args), pickle.loads(chunk))


# ------------------------------------------------------------------------------------ the results
def _format(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf" if value < 0 else "nan")
    return value


def _lines(rows: Iterable[dict[str, Any]], header: bool = False) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    if header:
        writer.writerow(SWEEP_COLUMNS)
    for row in rows:
        writer.writerow([_format(row[c]) for c in SWEEP_COLUMNS])
    return buffer.getvalue()


def _append(path: Path, text: str) -> None:
    """Append whole lines with one write, then sync (module docstring)."""
    data = text.encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        written = os.write(fd, data)
        while written < len(data):  # a short write (signal, full pipe): finish it
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)


def _repair(path: Path) -> None:
    """Cut a partial last line (a sweep killed while appending)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as handle:
            handle.truncate(data.rfind(b"\n") + 1)


def load_results(path: str | Path) -> Any:
    """The table of a sweep's results file, as a pandas DataFrame sorted by (sample, arm).

    A partial last line is ignored; a (sample, arm) pair present twice keeps its first row.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    MpcvsError
        When the file cannot be read or is not a sweep results file (the message names it).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MpcvsError(f"cannot read sweep results {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise MpcvsError(f"{path} is not a sweep results file (not UTF-8 text: byte {exc.start})") from None
    return _parse(text, str(path))


def _parse(text: str, source: str = "the sweep's rows") -> Any:
    """The sorted, de-duplicated table of the CSV ``text`` (a partial last line ignored); ``source``
    names the file in the errors."""
    import pandas as pd

    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    header = text.split("\n", 1)[0]
    if header.split(",") != list(SWEEP_COLUMNS):
        raise MpcvsError(f"{source} is not a sweep results file of this mpcvs version (its header is not "
                         f"{SWEEP_COLUMNS[0]},{SWEEP_COLUMNS[1]},...)")
    # pandas >= 3 reads floats back exactly by default (and deprecates the option)
    exact = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
    try:
        frame = pd.read_csv(io.StringIO(text), keep_default_na=False, na_values=["", "nan"], **exact)
    except (ValueError, pd.errors.ParserError) as exc:
        raise MpcvsError(f"{source} is not a readable sweep results file: {' '.join(str(exc).split())}") from None
    for column in ("sample", "arm"):
        if len(frame) and (not pd.api.types.is_integer_dtype(frame[column]) or (frame[column] < 0).any()):
            raise MpcvsError(f"{source} is not a readable sweep results file: its column {column!r} holds "
                             "values that are not non-negative integers")
    frame = frame.drop_duplicates(["sample", "arm"], keep="first")
    return frame.sort_values(["sample", "arm"], kind="stable").reset_index(drop=True)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold the exclusive lock of the results file ``path`` (module docstring) or refuse."""
    import fcntl

    lock = path.with_name(path.name + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ConfigurationError(f"sweep results file {str(path)!r} is in use by another sweep "
                                     f"(it holds {lock.name!r}); wait for it or choose another file") from None
        try:  # the lock of a file another sweep has just removed would lock nothing: retry
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def _prepare_output(sweep: Sweep, path: Path, resume: bool) -> set[tuple[int, int]]:
    """Create (or check, to resume) the results file and its description; the pairs done."""
    meta_path = path.with_name(path.name + ".json")
    description = sweep.describe()
    if path.exists() and path.stat().st_size > 0:
        if not resume:
            raise ConfigurationError(f"sweep results file {str(path)!r} exists; resume it or choose another file")
        try:
            previous = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):  # ValueError: not JSON, or not UTF-8
            previous = None
        if not isinstance(previous, dict):
            raise ConfigurationError(f"{str(path)!r} has no readable sweep description {meta_path.name!r}; "
                                     "cannot tell whether it is this sweep") from None
        for key, value in description.items():
            if key != "samples" and previous.get(key) != value:
                raise ConfigurationError(f"cannot resume {str(path)!r}: its sweep has {key} = {previous.get(key)!r}, "
                                         f"this one {value!r}")
        done = load_results(path)  # checked before the repair: a file that is not ours is left as it is
        if len(done) and int(done["arm"].max()) >= len(sweep.controllers):
            raise MpcvsError(f"{path} is not a readable sweep results file: arm {int(done['arm'].max())} "
                             f"of {len(sweep.controllers)} controllers")
        _repair(path)
        write_atomic(meta_path, lambda f: f.write(json.dumps(description, indent=2) + "\n"), mode="w")
        return set(zip(done["sample"].tolist(), done["arm"].tolist()))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(meta_path, lambda f: f.write(json.dumps(description, indent=2) + "\n"), mode="w")
    write_atomic(path, lambda f: f.write(_lines([], header=True)), mode="w")
    return set()


# ------------------------------------------------------------------------------------ executors
def _dask_client(scheduler: Any) -> tuple[Any, bool]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigurationError('a Dask scheduler needs dask.distributed: pip install "mpcvs[sweep]"') from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout="10s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigurationError(f"scheduler = {scheduler!r}: cannot connect ({exc})") from None


def run_sweep(sweep: Sweep, output: str | Path | None = None, *, workers: int | None = None,
              scheduler: Any = None, chunk_size: int | None = None, resume: bool = True,
              progress: bool | None = None) -> Any:
    """Run a sweep and return its table (pandas DataFrame, :data:`SWEEP_COLUMNS`, sorted).

    Parameters
    ----------
    sweep : Sweep
    output : path, optional
        The CSV results file, appended per chunk and resumed (module docstring); without it the table is only returned.
    workers : int, optional
        Local processes (>= 1; default: one per core); 1 runs in this process. With a scheduler: the cluster's
        worker threads (for the chunk size).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (or client): the chunks run on its workers.
    chunk_size : int, optional
        Samples per task (>= 1; default: about 8 tasks per worker, at most 200 samples).
    resume : bool
        Continue an existing results file of the same sweep (else an existing file is an error).
    progress : bool, optional
        Show a tqdm bar (default: when stderr is a terminal).

    Returns
    -------
    pandas.DataFrame
    """
    if chunk_size is not None:
        check_integer("chunk_size", chunk_size, minimum=1)
    if workers is not None:
        check_integer("workers", workers, minimum=1)
    sweep.check()  # the distribution, the scenario and every controller, before the file
    path = Path(output) if output is not None else None
    collected: list[dict[str, Any]] = []
    with contextlib.ExitStack() as stack:
        if path is not None:
            stack.enter_context(_locked(path))
        client, own_client = _dask_client(scheduler) if scheduler is not None else (None, False)
        if own_client:
            stack.callback(client.close)
        done = _prepare_output(sweep, path, resume) if path is not None else set()
        _execute(sweep, path, done, client, workers, chunk_size, progress, collected)
    # the table is read back from its CSV text in both cases, so it is the same table; a file
    # that a longer sweep of the same draws filled gives this sweep's samples only
    if path is None:
        return _parse(_lines(collected, header=True))
    frame = load_results(path)
    return frame[frame["sample"] < sweep.samples].reset_index(drop=True)


def _chunks(sweep: Sweep, done: set[tuple[int, int]], size: int) -> Iterator[list[tuple[Sample, list[int]]]]:
    """The work still to do, ``size`` samples a chunk, each sample drawn when its chunk is formed."""
    arms = range(len(sweep.controllers))
    jobs = ((i, [a for a in arms if (i, a) not in done]) for i in range(sweep.samples))
    todo = ((sweep.sample(i), a) for i, a in jobs if a)
    while chunk := list(itertools.islice(todo, size)):
        yield chunk


def _execute(sweep: Sweep, path: Path | None, done: set[tuple[int, int]], client: Any, workers: int | None,
             chunk_size: int | None, progress: bool | None, collected: list[dict[str, Any]]) -> None:
    """Run the chunks still to do, storing each as it finishes (in ``path``, else ``collected``);
    at most two chunks per worker are in flight, so samples are drawn as the sweep goes."""
    if client is not None:
        n_workers = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
    else:
        n_workers = (os.cpu_count() or 1) if workers is None else workers
    size = chunk_size or max(1, min(200, math.ceil(sweep.samples / (8 * n_workers))))
    total = sweep.samples * len(sweep.controllers) - sum(1 for s, _ in done if s < sweep.samples)
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=total, desc=f"sweep {sweep.scenario.name}", unit="run", file=sys.stderr, disable=not show)

    def store(rows: list[dict[str, Any]]) -> None:
        if path is not None:
            _append(path, _lines(rows))
        else:
            collected.extend(rows)
        bar.update(len(rows))

    args = (sweep.scenario, sweep.distribution, sweep.controllers, sweep.duration)
    chunks = _chunks(sweep, done, size)
    try:
        if client is not None:
            from distributed import wait as dask_wait

            # plain pickles: Dask's own array serialization may hand the worker read-only buffers
            # at other alignments, on which NumPy can round the last bit differently
            shared = client.scatter(pickle.dumps(args), broadcast=True)  # sent once, not with every chunk
            _pump(lambda chunk: client.submit(_run_pickled, shared, pickle.dumps(chunk), pure=False),
                  lambda pending: dask_wait(pending, return_when="FIRST_COMPLETED"), chunks, 2 * n_workers, store)
        elif n_workers == 1:
            for chunk in chunks:
                store(run_chunk(*args, chunk))
        else:
            pool = process_pool(n_workers, initializer=_watch_parent, initargs=(os.getpid(),))
            try:
                _pump(lambda chunk: pool.submit(run_chunk, *args, chunk),
                      lambda pending: wait(pending, return_when=FIRST_COMPLETED), chunks, 2 * n_workers, store)
            except BaseException:  # Ctrl-C, a failed chunk: do not wait for the running chunks
                # (the executor has no public way to stop its workers before Python 3.14)
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()


def _pump(submit: Any, wait_some: Any, chunks: Iterator[Any], in_flight: int, store: Any) -> None:
    """Keep ``in_flight`` chunks submitted, storing each result as it arrives (futures of
    concurrent.futures or Dask: ``wait_some(pending)`` returns ``(done, not_done)``)."""
    pending: set[Any] = set()
    try:
        for chunk in itertools.chain(chunks, [None]):
            if chunk is not None:
                pending.add(submit(chunk))
            while pending and (chunk is None or len(pending) >= in_flight):
                ready, pending = wait_some(pending)
                pending = set(pending)
                for future in ready:
                    store(future.result())
    except BaseException:
        for future in pending:
            future.cancel()
        raise
