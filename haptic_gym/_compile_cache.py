"""numba's on-disk cache for this package's compiled functions, and for nobody else's.

numba checks a cached function against its own source file only: a law edited in
``passivity.py`` would leave the tick cached from ``servo.py`` running the old law. So this
package's functions are cached in a directory named by a hash of the whole package's source,
which cannot go stale, and of the source of the PC-law plugins named for this process
(:mod:`haptic_gym.sim.laws`: the tick is compiled with their laws); older such directories are
removed. The directory is chosen once, at
import, in this order: inside ``NUMBA_CACHE_DIR`` when the user set one; the package's own
``__pycache__`` when it is writable; a user-wide cache (``$XDG_CACHE_HOME`` or ``~/.cache``,
``haptic-gym/``) for a read-only install; a directory of this process's own, dropped at exit,
when nothing is writable (every process then compiles). A log line (logger ``haptic_gym``,
level INFO) says which.

It is a numba cache *locator* that claims the files of this package only (numba asks its
locators in turn for each cached function; this one answers for nobody else): numba's
``config.CACHE_DIR`` and every other module's caching are left as they were.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.metadata
import importlib.util
import logging
import os
import shutil
import tempfile
from pathlib import Path

from numba.core import caching

__all__ = ["PACKAGE_DIR", "PC_LAWS_ENV", "cache_root", "install", "plugin_law_modules"]

PACKAGE_DIR = Path(__file__).resolve().parent
_log = logging.getLogger("haptic_gym")
_state: dict[str, Path | str | None] = {"root": None, "where": None}

#: The environment variable naming PC-law plugin modules (comma-separated).
PC_LAWS_ENV = "HAPTIC_GYM_PC_LAWS"
#: The entry-point group of PC-law plugin modules.
PC_LAWS_ENTRY_POINTS = "haptic_gym.pc_laws"


def plugin_law_modules() -> tuple[str, ...]:
    """The modules that declare PC laws beyond the built-ins (:mod:`haptic_gym.sim.laws`): those
    named in ``HAPTIC_GYM_PC_LAWS``, then the ``haptic_gym.pc_laws`` entry points' modules, each
    once, in that order."""
    named = [name.strip() for name in os.environ.get(PC_LAWS_ENV, "").split(",")]
    named += [point.module for point in
              importlib.metadata.entry_points(group=PC_LAWS_ENTRY_POINTS)]
    return tuple(dict.fromkeys(name for name in named if name))


def _plugin_source(module: str) -> bytes:
    """A plugin module's source, found without importing it (the package is being imported).

    Raises:
        ValueError: on a module that cannot be found.
    """
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        spec = None
    if spec is None or spec.origin is None or not Path(spec.origin).is_file():
        raise ValueError(f"PC-law plugin module {module!r} (from {PC_LAWS_ENV} or the "
                         f"{PC_LAWS_ENTRY_POINTS} entry points) cannot be found")
    return Path(spec.origin).read_bytes()


def _source_digest() -> str:
    digest = hashlib.sha1()
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
        digest.update(path.read_bytes())
    for module in plugin_law_modules():
        digest.update(module.encode())
        digest.update(_plugin_source(module))
    return digest.hexdigest()[:16]


def _usable(directory: Path) -> bool:
    """Whether ``directory`` exists (made if need be) and takes a file."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


def _user_cache_home() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")


def _choose_root() -> tuple[Path, str]:
    name = f"numba-{_source_digest()}"
    explicit = os.environ.get("NUMBA_CACHE_DIR")
    candidates = []
    if explicit:
        candidates.append((Path(explicit) / f"haptic_gym-{name}", "inside NUMBA_CACHE_DIR"))
    candidates += [(PACKAGE_DIR / "__pycache__" / name, "in the package's __pycache__"),
                   (_user_cache_home() / "haptic-gym" / name,
                    "in the user-wide cache (the package's own directory is read-only)")]
    for root, where in candidates:
        if _usable(root):
            for old in root.parent.glob(root.name.rsplit("-", 1)[0] + "-*"):
                if old != root and old.is_dir():
                    shutil.rmtree(old, ignore_errors=True)
            return root, where
    scratch = Path(tempfile.mkdtemp(prefix="haptic-gym-numba-"))
    atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    return scratch, ("in a directory of this process's own, removed at exit (nothing else is "
                     "writable: every process compiles)")


# numba 0.60 names the implementation class _CacheImpl, later releases CacheImpl.
_CACHE_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl


class PackageCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba's cache locator for the functions of this package (and only those)."""

    def __init__(self, py_func, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        relative = Path(py_file).resolve().parent.relative_to(PACKAGE_DIR)
        self._cache_path = str(cache_root() / relative)

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file: str):
        try:
            Path(py_file).resolve().relative_to(PACKAGE_DIR)
        except ValueError:
            return None  # not ours: numba's own locators decide
        return super().from_function(py_func, py_file)


def cache_root() -> Path:
    """The directory this package's compiled functions are cached in (chosen on first use)."""
    if _state["root"] is None:
        root, where = _choose_root()
        _state["root"], _state["where"] = root, where
        _log.info("haptic_gym: numba cache %s: %s", where, root)
    return Path(_state["root"])


def install() -> None:
    """Put :class:`PackageCacheLocator` first among numba's locators (once), and choose the
    cache directory."""
    locators = _CACHE_IMPL._locator_classes
    if PackageCacheLocator not in locators:
        locators.insert(0, PackageCacheLocator)
    cache_root()

