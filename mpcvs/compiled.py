"""Evaluate a CasADi Function as generated C code, called through ctypes.

Calling a small CasADi Function from Python costs tens of microseconds (argument conversion), more
than a whole classical control step should take. :class:`CompiledFunction` generates C code for the
Function once (CasADi's ``CodeGenerator``), compiles it with the system C compiler into a shared
library cached on disk (keyed by a hash of the source, written atomically), and calls it through
ctypes on preallocated NumPy buffers: about a microsecond per call.

Without a C compiler (or with ``backend="casadi"``) the same object evaluates the Function through
CasADi instead; results are identical, only slower. ``MPCVS_CACHE_DIR`` overrides the cache folder
and ``CC`` the compiler.

Inputs and outputs are reached by the names the Function declares (``f.input("pixels")``,
``f.output("twist")``), never by position. :func:`compiled` memoizes a *builder*: a pure function
of its arguments that returns the Function; the in-process cache key is derived from the builder and
the full structure of its arguments (:func:`fingerprint`), so a key cannot forget a parameter, and
the on-disk cache is keyed by the hash of the generated source.
"""

from __future__ import annotations

import copy
import ctypes
import dataclasses
import enum
import functools
import hashlib
import itertools
import os
import shutil
import subprocess
import sysconfig
import tempfile
import types
import warnings
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Hashable, Literal, Sequence

import casadi as ca
import numpy as np

from .errors import CompilationError

__all__ = ["CompiledFunction", "compiled", "compile_library", "cache_dir", "c_compiler", "fingerprint",
           "generated_source", "cache_report"]

Backend = Literal["auto", "c", "casadi"]
_C_FLAGS = ("-fPIC", "-shared")
#: Functions with more instructions than this are compiled with -Og instead of -O2: for the large
#: straight-line code of a condensed QP, gcc -O2 takes minutes where -Og takes seconds and the code
#: runs at most 30 % slower.
LARGE_FUNCTION = 5000
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def cache_dir() -> Path:
    """Folder of the compiled libraries (``MPCVS_CACHE_DIR`` or the user cache folder).

    Returns
    -------
    pathlib.Path
        The folder (not created).
    """
    env = os.environ.get("MPCVS_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mpcvs"


def c_compiler() -> str | None:
    """Path of the C compiler to use, or None when there is none.

    Returns
    -------
    str or None
        The compiler's path (``CC`` or ``cc``/``gcc``/``clang`` on the path).
    """
    candidates = [os.environ.get("CC"), (sysconfig.get_config_var("CC") or "").split(" ")[0], "cc", "gcc", "clang"]
    for name in candidates:
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def compile_library(source: str | Sequence[str], name: str, optimization: str = "-O2") -> Path:
    """Compile C source into a shared library in the cache folder, once per source and flags.

    Several sources (each a whole translation unit, e.g. one :func:`generated_source` per Function
    with its own ``name``) are compiled into objects in parallel, one compiler process per core,
    the largest first, and linked into one library: the compile time of generated code grows
    faster than its size, and the parts use both cores.

    Parameters
    ----------
    source : str or sequence of str
        C source, or the sources of the library's objects.
    name : str
        Base name of the library.
    optimization : str, optional
        Optimization flag of the compiler.

    Returns
    -------
    pathlib.Path
        The library (reused when it exists).

    Raises
    ------
    CompilationError
        No C compiler, or the compilation failed.
    """
    compiler = c_compiler()
    if compiler is None:
        raise CompilationError("no C compiler found (set CC)")
    sources = [source] if isinstance(source, str) else list(source)
    flags = (optimization, *_C_FLAGS)
    digest = hashlib.sha256(("\0".join(sources) + compiler + " ".join(flags)).encode()).hexdigest()[:20]
    folder = cache_dir()
    library = folder / f"{name}_{digest}.so"
    if library.exists():
        return library
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        out = Path(tmp) / "lib.so"
        if len(sources) == 1:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_text(sources[0])
            _run_compiler(name, [compiler, *flags, str(c_file), "-o", str(out), "-lm"])
        else:
            objects = [Path(tmp) / f"{name}_{i}.o" for i in range(len(sources))]
            jobs = []
            for i in sorted(range(len(sources)), key=lambda i: -len(sources[i])):
                c_file = Path(tmp) / f"{name}_{i}.c"
                c_file.write_text(sources[i])
                jobs.append([compiler, optimization, "-fPIC", "-c", str(c_file), "-o", str(objects[i])])
            with ThreadPoolExecutor(max_workers=max(1, min(len(jobs), os.cpu_count() or 1))) as pool:
                list(pool.map(lambda command: _run_compiler(name, command), jobs))
            _run_compiler(name, [compiler, "-shared", *map(str, objects), "-o", str(out), "-lm"])
        os.replace(out, library)  # atomic: a concurrent reader sees the whole file or none
    return library


def _run_compiler(name: str, command: list[str]) -> None:
    """Run one compiler command; :class:`CompilationError` with its message if it fails."""
    proc = subprocess.run(command, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompilationError(f"compiling {name} failed: {proc.stderr.strip()[:2000]}")


def generated_source(functions: Sequence[ca.Function], options: dict[str, Any] | None = None,
                     name: str = "mpcvs_generated") -> str:
    """C source of ``functions`` (CasADi's ``CodeGenerator``), as a string: nothing is written to
    the working directory.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The functions to generate.
    options : dict, optional
        Options of ``casadi.CodeGenerator``.
    name : str, optional
        The generator's name, the prefix of the helpers it defines (give the sources linked into
        one library different names).

    Returns
    -------
    str
        The C source.
    """
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False, **(options or {})})
    for function in functions:
        generator.add(function)
    return generator.dump()


@dataclass(frozen=True)
class NativeCode:
    """A compiled, loaded Function: its C symbol and the sizes of its work arrays."""

    symbol: Any
    library: Any
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int

    path: str = ""

    @classmethod
    def build(cls, function: ca.Function) -> "NativeCode":
        """Generate C for ``function``, compile it (cached on disk) and load it."""
        optimization = "-O2" if function.n_instructions() <= LARGE_FUNCTION else "-Og"
        source = generated_source([function], {"casadi_int": "long long int"})
        return cls.load(function, compile_library(source, function.name(), optimization))

    @classmethod
    def load(cls, function: ca.Function, path: Path) -> "NativeCode":
        """Load the compiled library of ``function`` at ``path``."""
        library = ctypes.CDLL(str(path))
        symbol = getattr(library, function.name())
        symbol.restype = ctypes.c_int
        return cls(symbol, library, function.sz_arg(), function.sz_res(), function.sz_iw(), function.sz_w(),
                   str(path))


def _views(sizes: Sequence[int]) -> tuple[list[np.ndarray], list[int]]:
    """Consecutive zero vectors of the given sizes in one block, and their addresses."""
    block = np.zeros(max(sum(sizes), 1))
    base, starts = block.ctypes.data, [0, *itertools.accumulate(sizes)][:-1]
    views = [block[start:start + size] for start, size in zip(starts, sizes)]
    return views, [base + 8 * start for start in starts]


class CompiledFunction:
    """A CasADi Function with preallocated dense input and output buffers.

    Write the inputs into :attr:`inputs` (column-major, as CasADi stores matrices) or pass them to
    :meth:`__call__`; the outputs are written into :attr:`outputs`, which are reused by the next
    call (copy what you keep).

    Parameters
    ----------
    function : casadi.Function
        The function; its inputs must be dense.
    backend : {"auto", "c", "casadi"}
        ``"c"`` compiles (raises :class:`~mpcvs.errors.CompilationError` if that fails),
        ``"casadi"`` evaluates through CasADi, ``"auto"`` compiles when a C compiler is available.
    native : NativeCode, optional
        Already compiled code of ``function`` (see :func:`compiled`).
    sparse_outputs : bool
        Keep the outputs' sparsity: each output buffer holds the structural nonzeros in CSC order
        (:meth:`output_sparsity`); by default the outputs are densified.
    """

    def __init__(self, function: ca.Function, backend: Backend = "auto", native: NativeCode | None = None,
                 sparse_outputs: bool = False):
        if backend not in ("auto", "c", "casadi"):
            raise ValueError(f"backend must be 'auto', 'c' or 'casadi', got {backend!r}")
        if not sparse_outputs and any(not function.sparsity_out(i).is_dense() for i in range(function.n_out())):
            symbols = function.sx_in() if function.is_a("SXFunction") else function.mx_in()
            function = ca.Function(function.name(), symbols, [ca.densify(o) for o in function.call(symbols)],
                                   function.name_in(), function.name_out())
        self.function = function
        self.input_shapes = [function.size_in(i) for i in range(function.n_in())]
        for i, (rows, cols) in enumerate(self.input_shapes):
            if function.nnz_in(i) != rows * cols:
                raise ValueError(f"input {function.name_in(i)} of {function.name()} must be dense")
        self.output_shapes = [function.size_out(i) for i in range(function.n_out())]
        self._output_nonzeros = [function.nnz_out(i) for i in range(function.n_out())]
        self._in_index = {function.name_in(i): i for i in range(function.n_in())}
        self._out_index = {function.name_out(i): i for i in range(function.n_out())}
        self.native: NativeCode | None = None
        if backend != "casadi":
            try:
                self.native = native or NativeCode.build(function)
            except CompilationError as exc:
                if backend == "c":
                    raise
                warnings.warn(f"mpcvs: evaluating {function.name()} through CasADi (slower): {exc}",
                              RuntimeWarning, stacklevel=2)
        self.backend = "c" if self.native is not None else "casadi"
        self._allocate()

    def _allocate(self) -> None:
        """Fresh zero input and output buffers (and the C call's pointers to them).

        The inputs are views into one block of memory and the outputs into another, so the
        pointer arrays of the C call are computed from two base addresses."""
        self.inputs, in_addresses = _views([r * c for r, c in self.input_shapes])
        self.outputs, out_addresses = _views(self._output_nonzeros)
        if self.native is not None:
            n = self.native
            self._arg = (ctypes.c_void_p * max(n.sz_arg, 1))(*in_addresses)
            self._res = (ctypes.c_void_p * max(n.sz_res, 1))(*out_addresses)
            self._iw = (ctypes.c_longlong * max(n.sz_iw, 1))()
            self._w = np.zeros(max(n.sz_w, 1))
            self._w_ptr = self._w.ctypes.data_as(_DOUBLE_P)

    def fresh(self) -> "CompiledFunction":
        """Another instance of the same function and code with its own zero buffers (no CasADi
        queries, no compilation: what :func:`compiled` returns for a structure it has built).

        Returns
        -------
        CompiledFunction
            The new instance.
        """
        other = copy.copy(self)
        other._allocate()
        return other

    def _index(self, table: dict[str, int], name: str | int, kind: str) -> int:
        if isinstance(name, int):
            return name
        try:
            return table[name]
        except KeyError:
            raise KeyError(f"{self.function.name()} has no {kind} {name!r} (it has {sorted(table)})") from None

    def input(self, name: str) -> np.ndarray:
        """The buffer of input ``name`` (write into it; column-major for matrices).

        Parameters
        ----------
        name : str
            Name of the input.

        Returns
        -------
        numpy.ndarray
            The input's buffer (its nonzeros, column-major).
        """
        return self.inputs[self._index(self._in_index, name, "input")]

    def input_matrix(self, name: str) -> np.ndarray:
        """The buffer of input ``name`` seen as its matrix (a column-major view: assigning a
        matrix into it, ``view[:] = M``, fills the buffer without a temporary copy).

        Parameters
        ----------
        name : str
            Name of the input.

        Returns
        -------
        numpy.ndarray
            A column-major matrix view on the buffer.
        """
        index = self._index(self._in_index, name, "input")
        rows, cols = self.input_shapes[index]
        return self.inputs[index].reshape((rows, cols), order="F")

    def output(self, name: str) -> np.ndarray:
        """The buffer of output ``name`` after :meth:`evaluate` (reused by the next call).

        Parameters
        ----------
        name : str
            Name of the output.

        Returns
        -------
        numpy.ndarray
            The output's buffer.
        """
        return self.outputs[self._index(self._out_index, name, "output")]

    def set(self, name: str, value: Any) -> None:
        """Copy ``value`` into input ``name`` (matrices are stored column by column).

        Parameters
        ----------
        name : str
            Name of the input.
        value : array_like
            The value, of the input's shape.
        """
        arr = np.asarray(value, dtype=float)
        self.input(name)[:] = arr.ravel(order="F") if arr.ndim > 1 else arr

    def __call__(self, *values: Sequence[float] | np.ndarray) -> list[np.ndarray]:
        """Evaluate; positional ``values`` (if given) are copied into the inputs first."""
        for buffer, value in zip(self.inputs, values):
            arr = np.asarray(value, dtype=float)
            buffer[:] = arr.ravel(order="F") if arr.ndim > 1 else arr
        return self.evaluate()

    def evaluate(self) -> list[np.ndarray]:
        """Evaluate on the current contents of :attr:`inputs`; returns :attr:`outputs`.

        Returns
        -------
        list of numpy.ndarray
            The output buffers.
        """
        if self.native is not None:
            self.native.symbol(self._arg, self._res, self._iw, self._w_ptr, 0)
        else:
            results = self.function.call([ca.DM(b.reshape(shape, order="F"))
                                          for b, shape in zip(self.inputs, self.input_shapes)])
            for buffer, value in zip(self.outputs, results):
                buffer[:] = value.nonzeros()
        return self.outputs

    def output_matrix(self, name: str | int) -> np.ndarray:
        """Dense output ``name`` reshaped to its matrix shape (a view on the buffer).

        Parameters
        ----------
        name : str or int
            Name or index of the output.

        Returns
        -------
        numpy.ndarray
            The dense output as a matrix view.
        """
        index = self._index(self._out_index, name, "output")
        rows, cols = self.output_shapes[index]
        return self.outputs[index].reshape((rows, cols), order="F")

    def output_sparsity(self, name: str | int) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
        """``(shape, colind, row)``: the CSC pattern of output ``index`` (its buffer holds the
        nonzeros in this order, as ``scipy.sparse.csc_matrix((data, row, colind), shape)`` reads them).

        Parameters
        ----------
        name : str or int
            Name or index of the output.

        Returns
        -------
        shape : tuple of int
            The output's shape.
        colind : numpy.ndarray
            CSC column pointers.
        row : numpy.ndarray
            CSC row indices.
        """
        sp = self.function.sparsity_out(self._index(self._out_index, name, "output"))
        return (sp.size1(), sp.size2()), np.array(sp.colind(), dtype=np.int64), np.array(sp.row(), dtype=np.int64)


def _function_fingerprint(value: types.FunctionType) -> Hashable:
    """The fingerprint of a function: module, name, code, constants, defaults and closure."""
    closure = tuple(fingerprint(c.cell_contents) if c.cell_contents is not value else "self"
                    for c in value.__closure__ or ())
    code = value.__code__
    return ("function", value.__module__, value.__qualname__, code.co_code, code.co_firstlineno,
            fingerprint(tuple(c for c in code.co_consts if not isinstance(c, types.CodeType))),
            fingerprint(value.__defaults__), fingerprint(value.__kwdefaults__), closure)


def fingerprint(value: Any) -> Hashable:
    """A hashable description of the whole structure of ``value``.

    Numbers, strings, sequences, mappings, arrays (shape, type and bytes), enums, functions (module,
    qualified name, defaults and closure), bound methods (their object and function), dataclasses
    and plain objects (their type and every public attribute). Two values with equal fingerprints
    build the same CasADi Function when given to the same pure builder.

    Parameters
    ----------
    value : object
        Any argument of a builder.

    Returns
    -------
    collections.abc.Hashable
        Equal for values of equal structure.
    """
    if value is None or isinstance(value, (bool, int, float, str, bytes, complex)):
        return (type(value).__name__, value)
    if isinstance(value, enum.Enum):
        return ("enum", type(value).__qualname__, value.name)
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, value.tobytes())
    if isinstance(value, np.generic):
        return ("scalar", str(value.dtype), value.item())
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, tuple(fingerprint(v) for v in value))
    if isinstance(value, (set, frozenset)):
        return ("set", tuple(sorted(repr(fingerprint(v)) for v in value)))
    if isinstance(value, dict):
        return ("dict", tuple(sorted((repr(k), fingerprint(v)) for k, v in value.items())))
    if isinstance(value, types.MethodType):
        return ("method", fingerprint(value.__self__), value.__func__.__qualname__)
    if isinstance(value, types.FunctionType):
        if value.__closure__ is None:  # a closure's cells may change; a plain function's code does not
            known = _FUNCTION_FINGERPRINTS.get(value)
            if known is None:
                known = _FUNCTION_FINGERPRINTS[value] = _function_fingerprint(value)
            return known
        return _function_fingerprint(value)
    if isinstance(value, functools.partial):
        return ("partial", fingerprint(value.func), fingerprint(value.args), fingerprint(value.keywords))
    if isinstance(value, type):
        return ("class", value.__module__, value.__qualname__)
    head = (type(value).__module__, type(value).__qualname__)
    if dataclasses.is_dataclass(value):
        return (*head, tuple((f.name, fingerprint(getattr(value, f.name))) for f in dataclasses.fields(value)))
    if hasattr(value, "__dict__"):
        return (*head, fingerprint({k: v for k, v in vars(value).items() if not k.startswith("_")}))
    raise TypeError(f"cannot fingerprint a {type(value).__name__}")


_BUILT: dict[Hashable, CompiledFunction] = {}
_FUNCTION_FINGERPRINTS: "weakref.WeakKeyDictionary[types.FunctionType, Hashable]" = weakref.WeakKeyDictionary()


def compiled(build: Callable[..., ca.Function], *args: Any, backend: Backend = "auto",
             sparse_outputs: bool = False) -> CompiledFunction:
    """A :class:`CompiledFunction` of ``build(*args)``, built and compiled once per structure.

    ``build`` must be a pure function of its arguments. Later calls with arguments of the same
    :func:`fingerprint` (in this process) reuse the Function and its loaded library and only
    allocate fresh buffers (:meth:`CompiledFunction.fresh`), so a controller's ``reset`` costs
    microseconds, not a compilation.

    Parameters
    ----------
    build : callable
        Pure function of ``args`` returning a ``casadi.Function``.
    *args : object
        Its arguments; their :func:`fingerprint` keys the cache.
    backend : {'auto', 'c', 'casadi'}, optional
        Generated C (``'c'``), CasADi's virtual machine (``'casadi'``) or C when a compiler is there.
    sparse_outputs : bool, optional
        Keep the outputs' nonzeros only (see :meth:`CompiledFunction.output_sparsity`).

    Returns
    -------
    CompiledFunction
        The function with its own buffers.
    """
    cache_key = (fingerprint(build), fingerprint(args), backend, sparse_outputs)
    if cache_key not in _BUILT:
        _BUILT[cache_key] = _stored(cache_key, build, args, backend, sparse_outputs)
    return _BUILT[cache_key].fresh()


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    """A digest of every source file of mpcvs and of the CasADi version: what a builder's output
    depends on besides its arguments (a stored Function is used only by the same code)."""
    digest = hashlib.sha256(ca.__version__.encode())
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.relative_to(Path(__file__).parent).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stored(cache_key: Hashable, build: Callable[..., ca.Function], args: Sequence[Any], backend: Backend,
            sparse_outputs: bool) -> CompiledFunction:
    """The CompiledFunction of ``build(*args)``, across processes: the Function (as CasADi
    serializes it) and the path of its compiled library are stored under a digest of the key and
    of the code (:func:`_code_digest`), so a new process loads them instead of building the
    symbolic graph and generating its C source again (seconds for a condensed QP). A store that
    cannot be read or written is rebuilt, never trusted."""
    digest = hashlib.sha256((repr(cache_key) + _code_digest()).encode()).hexdigest()[:24]
    folder = cache_dir() / "functions"
    stored, record = folder / f"{digest}.casadi", folder / f"{digest}.library"
    function = native = None
    try:
        function = ca.Function.load(str(stored))
        if backend != "casadi" and record.exists() and Path(record.read_text()).exists():
            native = NativeCode.load(function, Path(record.read_text()))
    except (RuntimeError, OSError, AttributeError):
        function = native = None
    fresh = function is None
    result = CompiledFunction(build(*args) if fresh else function, backend=backend, native=native,
                              sparse_outputs=sparse_outputs)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if fresh:
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                result.function.save(str(Path(tmp) / "f.casadi"))
                os.replace(Path(tmp) / "f.casadi", stored)  # atomic: whole or absent
        if result.native is not None and (fresh or native is None):
            with tempfile.NamedTemporaryFile("w", dir=folder, delete=False) as handle:
                handle.write(result.native.path)
            os.replace(handle.name, record)
    except (RuntimeError, OSError):
        pass  # a read-only cache: this process keeps its build
    return result


def cache_report() -> list[str]:
    """What keys the compiled-function cache, as lines (``mpcvs list --cache``): its folder, the
    compiler, the digest of the code and of CasADi's version every stored Function's key includes
    (:func:`_code_digest`), and the entries on disk. An entry's own key is that digest with the
    builder and the :func:`fingerprint` of its arguments -- the structure of a problem, not its
    numbers: a rig's target placement is not part of it (:meth:`mpcvs.rigs.base.Rig.structure`).

    Returns
    -------
    list of str
        The report's lines.
    """
    folder = cache_dir()
    functions = folder / "functions"
    stored = sorted(functions.glob("*.casadi")) if functions.is_dir() else []
    libraries = sorted(folder.glob("*.so")) if folder.is_dir() else []
    return [f"cache folder: {folder}" + ("" if folder.is_dir() else " (absent)"),
            f"C compiler: {c_compiler() or 'none (CasADi evaluates)'}",
            f"code key (mpcvs sources + CasADi {ca.__version__}): {_code_digest()[:24]}",
            f"stored functions: {len(stored)}, compiled libraries: {len(libraries)}"]
