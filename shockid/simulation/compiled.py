"""Compiled model functions, cached on disk: the C compiler runs once per model structure, not per process.

CVODES and IDAS call two functions of an integrator at every step: ``daeF`` (the right-hand side)
and ``jacF`` (its exact, sparse Jacobian with respect to the states, which the Newton iteration
factorises). Both are built from the DAE's SX (or MX) graph exactly as CasADi builds them
(``Function.factory`` with the integrator's own names), generated as C, compiled to one shared
library and loaded with ``casadi.external``; the integrator is then built on the symbolic DAE with
the compiled pair in its function cache (the ``cache`` option), so it calls them directly, and its
other functions stay interpreted: derivatives of the integrator (forward and adjoint sensitivities,
used rarely) are built from the symbolic DAE. Measured for issue 13 (the twin-tube sine, in one
run): 1.5 times less CPU per step than integrating a compiled DAE function (the earlier layout,
whose Jacobian CasADi assembled by colouring from its forward derivative through an MX wrapper).

The library is kept in the cache directory under a key that hashes the serialized functions, the
CasADi version, the compiler (its path, size and date) and the flags, so a second process loads it
in milliseconds and any change of model, CasADi or compiler builds a new entry.

An entry is ``<name>-<key>.so`` with ``<name>-<key>.json`` beside it (what was built and the
sha256 of the library). Builders take a lock per entry and write to temporary files that are
renamed into place; an entry whose library does not match its recorded sha256, fails to load or
has the wrong signature is rebuilt. A shared library is code this process will run: the cache
directory is created private to the user (mode 0700) and an entry (or the directory) that is not
owned by the user, or is writable by group or others, is not loaded (entries are rebuilt; an
unsafe directory turns compiling off with a warning). Without a C compiler, or when compiling
fails, one warning is given and the interpreted functions are used.

The cache lives in the user's cache directory (``platformdirs``: ``$XDG_CACHE_HOME/shockid`` or
``~/.cache/shockid`` on Linux), in ``compiled/``; ``SHOCKID_CACHE_DIR`` moves it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import stat
import subprocess
import tempfile
import time
import warnings
from functools import lru_cache
from pathlib import Path

import casadi as ca

from shockid.simulation.settings import SolverSettings

CACHE_ENV = "SHOCKID_CACHE_DIR"
COMPILER_ENV = "CC"
FLAGS = ("-O2", "-shared", "-fPIC")
LOCK_TIMEOUT_S = 600.0
FORMAT = 2  # bump when the layout of an entry changes (2: the solver functions daeF and jacF)
# the functions CVODES/IDAS call at every step, with the outputs CasADi gives them (sundials_interface.cpp)
SOLVER_FUNCTIONS = {"daeF": ("ode", "alg"), "jacF": ("jac:ode:x", "jac:alg:x", "jac:ode:z", "jac:alg:z")}
DAE_INPUTS = ("t", "x", "z", "p", "u")

_warned: set[str] = set()
_loaded: dict[str, ca.Function] = {}


def cache_dir() -> Path:
    """The folder of the compiled entries (created on first build, mode 0700)."""
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("shockid", appauthor=False)) / "compiled"


class IntegratorFactory:
    """``casadi.integrator`` of one SX ``dae`` on any output grid, with the settings' method and
    tolerances (plus ``options``), calling the compiled ``daeF`` and ``jacF`` when ``settings.jit``
    (see :func:`compiled_solver_functions`). The DAE function and the compiled pair are built once,
    so an integrator on a new grid costs only CasADi's construction."""

    def __init__(self, name: str, settings: SolverSettings, dae: dict, options: dict | None = None):
        self.name, self.method = name, settings.method
        self.oracle = dae_function(name, dae)
        self.options = {**settings.casadi_options(), **(options or {})}
        functions = compiled_solver_functions(self.oracle) if settings.jit else None
        if functions:  # derivatives of the integrator build their own functions from the oracle (the compiled
            # ones have no derivatives; without the empty cache the augmented integrator would inherit them)
            self.options["cache"] = functions
            self.options["augmented_options"] = {**self.options.get("augmented_options", {}), "cache": {}}

    def __call__(self, t0: float, grid) -> ca.Function:
        return ca.integrator(self.name, self.method, self.oracle, t0, list(grid), self.options)


def build_integrator(name: str, settings: SolverSettings, dae: dict, t0: float, grid, options: dict | None = None):
    """The integrator of ``dae`` from ``t0`` over ``grid`` (see :class:`IntegratorFactory`)."""
    return IntegratorFactory(name, settings, dae, options)(t0, grid)


def compiled_solver_functions(oracle: ca.Function) -> dict[str, ca.Function] | None:
    """The compiled ``{"daeF": ..., "jacF": ...}`` of an integrator's DAE ``oracle`` (see :func:`dae_function`)
    for its ``cache`` option: built as the integrator builds them (``Function.factory`` with its names, so the
    same inputs, outputs and sparsity), compiled on a miss and loaded from the on-disk cache otherwise; None
    (with one warning) if they cannot be compiled."""
    functions = [oracle.factory(fname, list(DAE_INPUTS), list(outputs)) for fname, outputs in SOLVER_FUNCTIONS.items()]
    compiled = compiled_functions(oracle.name(), functions)
    return None if compiled is None else {f.name(): f for f in compiled}


def dae_function(name: str, dae: dict) -> ca.Function:
    """``name(t, x, z, p, u) -> (ode, alg, quad, zero)``: the signature an integrator takes as its DAE."""
    symbol = type(dae["x"])  # ca.SX, or ca.MX for a model that looks data up by a symbolic index
    empty = symbol(0, 1)
    t = dae.get("t", symbol.sym("t"))
    return ca.Function(name, [t, dae["x"], empty, dae["p"], empty], [ca.densify(dae["ode"]), empty, empty, empty],
                       ca.dyn_in(), ca.dyn_out())


def compiled_functions(name: str, functions: list[ca.Function]) -> list[ca.Function] | None:
    """``functions`` compiled into one library ``name`` and loaded from the cache (built on a miss), or None
    (with one warning) when no C compiler works or the cache directory is not safe."""
    compiler = _compiler()
    if compiler is None:
        _warn_once("no C compiler", f"no C compiler found (set {COMPILER_ENV} or install cc): the model runs "
                                    "interpreted (slower); pass --no-jit to silence this")
        return None
    key = entry_key(functions, compiler)
    if key in _loaded:
        return _loaded[key]
    folder = cache_dir()
    problem = _prepare_folder(folder)
    if problem:
        _warn_once("unsafe cache", f"{problem}: compiled models are not cached or loaded; the model runs interpreted")
        return None
    library = folder / f"{name}-{key[:32]}.so"
    loaded = _load(functions, library, key)
    if loaded is None:
        from filelock import FileLock

        with FileLock(str(library.with_suffix(".lock")), timeout=LOCK_TIMEOUT_S):
            loaded = _load(functions, library, key)  # another process may have built it meanwhile
            if loaded is None:
                try:
                    _build(name, functions, library, key, compiler)
                except (OSError, subprocess.CalledProcessError) as err:
                    detail = getattr(err, "stderr", "") or str(err)
                    _warn_once("compile failed", f"compiling the model with {compiler[0]} failed "
                                                 f"({detail.strip().splitlines()[-1] if detail.strip() else err}): "
                                                 "the model runs interpreted")
                    return None
                loaded = _load(functions, library, key)
                if loaded is None:
                    _warn_once("load failed", f"the compiled model {library} does not load: the model runs interpreted")
                    return None
    _loaded[key] = loaded
    return loaded


def entry_key(functions: list[ca.Function], compiler: tuple[str, ...]) -> str:
    """sha256 of the serialized functions, the CasADi version, the compiler and the flags."""
    digest = hashlib.sha256()
    for part in (f"format {FORMAT}", ca.__version__, *_compiler_identity(compiler), *FLAGS,
                 *(f.serialize() for f in functions)):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()


@lru_cache(maxsize=4)
def _compiler_identity(compiler: tuple[str, ...]) -> tuple[str, ...]:
    """The compiler's resolved path with its size and modification time (changes with an upgrade)."""
    path = os.path.realpath(shutil.which(compiler[0]) or compiler[0])
    info = os.stat(path)
    return (*compiler[1:], path, str(info.st_size), str(info.st_mtime_ns))


def _compiler() -> tuple[str, ...] | None:
    """The C compiler command (``$CC`` or ``cc``, then ``gcc``, ``clang``), or None."""
    configured = shlex.split(os.environ.get(COMPILER_ENV, ""))
    for command in ([configured] if configured else []) + [["cc"], ["gcc"], ["clang"]]:
        if shutil.which(command[0]):
            return tuple(command)
    return None


def _prepare_folder(folder: Path) -> str:
    """Create the cache folder private to the user; a reason why it is unsafe, or ''."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = folder.stat()
    except OSError as err:
        return f"cannot create the cache folder {folder} ({err.strerror or err})"
    if info.st_uid != os.getuid():
        return f"the cache folder {folder} belongs to another user"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        try:
            folder.chmod(0o700)
        except OSError:
            return f"the cache folder {folder} is writable by others"
    return ""


def unsafe_reason(path: Path) -> str:
    """Why the file at ``path`` must not be loaded (another owner, writable by group or others), or ''."""
    info = path.lstat()
    if not stat.S_ISREG(info.st_mode):
        return "not a regular file"
    if info.st_uid != os.getuid():
        return "owned by another user"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "writable by group or others"
    return ""


def _load(functions: list[ca.Function], library: Path, key: str) -> list[ca.Function] | None:
    """The entry's functions if the library and its record are present, safe, intact and of the right
    signatures; None otherwise (the entry will be rebuilt)."""
    record_path = library.with_suffix(".json")
    try:
        if unsafe_reason(library) or unsafe_reason(record_path):
            return None
        record = json.loads(record_path.read_text())
        if record.get("key") != key or record.get("sha256") != hashlib.sha256(library.read_bytes()).hexdigest():
            return None
        loaded = [ca.external(f.name(), str(library)) for f in functions]
    except (OSError, ValueError, RuntimeError):
        return None
    same = all(_same_signature(a, b) for a, b in zip(loaded, functions))
    return loaded if same else None


def _same_signature(loaded: ca.Function, function: ca.Function) -> bool:
    return (loaded.n_in() == function.n_in() and loaded.n_out() == function.n_out()
            and all(loaded.sparsity_in(i) == function.sparsity_in(i) for i in range(function.n_in()))
            and all(loaded.sparsity_out(i) == function.sparsity_out(i) for i in range(function.n_out())))


def _build(name: str, functions: list[ca.Function], library: Path, key: str, compiler: tuple[str, ...]) -> None:
    """Generate C for ``functions``, compile them into one library, and rename the library and its record into
    place (the caller holds the entry's lock)."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-") as work:
        source = f"{name}.c"
        generator = ca.CodeGenerator(source, {"with_header": False})
        for function in functions:
            generator.add(function)
        generator.generate(work + os.sep)
        built = Path(work) / "library.so"
        subprocess.run([*compiler, *FLAGS, "-o", str(built), str(Path(work) / source), "-lm"],
                       check=True, capture_output=True, text=True)
        built.chmod(0o700)
        record = {"key": key, "function": name, "functions": [f.name() for f in functions], "casadi": ca.__version__,
                  "compiler": list(_compiler_identity(compiler)), "flags": list(FLAGS),
                  "sha256": hashlib.sha256(built.read_bytes()).hexdigest(),
                  "build_time_s": time.perf_counter() - start, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        record_tmp = Path(work) / "record.json"
        record_tmp.write_text(json.dumps(record, indent=2) + "\n")
        record_tmp.chmod(0o600)
        os.replace(built, library)
        os.replace(record_tmp, library.with_suffix(".json"))


def _warn_once(kind: str, message: str) -> None:
    if kind not in _warned:
        _warned.add(kind)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def cache_entries(folder: Path | None = None) -> list[dict]:
    """The records of the cached entries (with ``library``, ``size_bytes`` and ``safe``)."""
    folder = cache_dir() if folder is None else folder
    entries = []
    for record_path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        library = record_path.with_suffix(".so")
        try:
            record = json.loads(record_path.read_text())
            size = library.stat().st_size
            safe = not unsafe_reason(library)
        except (OSError, ValueError):
            record, size, safe = {}, 0, False
        entries.append({**record, "library": str(library), "size_bytes": size, "safe": safe})
    return entries


def clear_cache(folder: Path | None = None) -> int:
    """Remove every entry (libraries, records, locks, unfinished builds); the number of libraries removed."""
    folder = cache_dir() if folder is None else folder
    if not folder.is_dir():
        return 0
    removed = 0
    for path in folder.iterdir():
        if path.name.startswith(".build-") and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        elif path.suffix in (".so", ".json", ".lock"):
            removed += path.suffix == ".so"
            path.unlink(missing_ok=True)
    _loaded.clear()
    return removed
