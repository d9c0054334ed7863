"""The cache on disk: results keyed by hashes of their inputs and of stlc itself.

What is cached (see the callers): the generated kernels of a (model, spec) pair
(:func:`stlc.task.load_task`), and the shared results of a certification — rates, δ⁰ results,
the Δ_d nominal cells, every method's result with its tube — through
:meth:`stlc.certify.context.Context.cached`, and the results of Monte Carlo and the falsifier
of ``stlc check`` (:func:`stlc.pipeline._stage_cached`).
A run with ``--no-cache`` (``cache=False`` in the Python API) neither reads nor writes it.

**Where.**  ``$STLC_CACHE_DIR`` if set, else the user's cache folder: platformdirs'
``user_cache_dir("stlc")`` when platformdirs is installed, else the same folder found here: ``$XDG_CACHE_HOME/stlc`` (an absolute ``XDG_CACHE_HOME`` only, as the XDG spec
says) or ``~/.cache/stlc`` on Linux and the BSDs, ``~/Library/Caches/stlc`` on macOS,
``%LOCALAPPDATA%\\stlc\\Cache`` on Windows.  Entries live in a sub-folder per entry layout
(``v1/``), one file each, named ``<kind>-<key>``.

**Keys.**  :func:`key` is the SHA-256 of the canonical JSON of the inputs, together with
:func:`code_fingerprint`: stlc's version, the digest of its own source files, and the versions
of Python, numpy, scipy, sympy and lark.  The source digest is there because a version number
alone does not change when an editable install, a patched copy or a development checkout
changes the code that computed an entry.  Nothing in a key is a file name or a time.

**Safety.**
* Writes are atomic: a temporary file in the same folder, then :func:`os.replace`; concurrent
  runs may write the same entry, and a reader sees either nothing or a whole entry.
* Every entry carries its kind, key, length and SHA-256 in a header; an entry that does not
  match (truncated, corrupted, renamed) is deleted and reads as a miss, so it is rewritten.
* Entries are read only from this folder, never from a path a spec or model names.  Some
  entries are executable in effect (kernel source that is compiled, pickles), so on POSIX the
  folder must belong to the user and be writable by nobody else (it is created ``0700``); if
  it is not, the cache is not used and one line on stderr says why.  Pickles are read with an
  unpickler that only builds numpy arrays and stlc's own classes (no functions, no other
  modules), a second line of defence.
* The size is bounded: beyond ``$STLC_CACHE_SIZE`` (default 1 GiB; ``500MB``, ``2GiB`` or a
  number of bytes) the least recently used entries are deleted (a hit refreshes an entry).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import pickle
import re
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

from .errors import UsageError

ENV_DIR = "STLC_CACHE_DIR"
ENV_SIZE = "STLC_CACHE_SIZE"
DEFAULT_LIMIT = 1 << 30

#: the entry layout; a new layout lives in a new sub-folder, so old entries are never misread
LAYOUT = 1
_MAGIC = b"stlc-cache\n"
_TMP_PREFIX = ".tmp-"
_KIND = re.compile(r"[a-z][a-z0-9_]{0,31}")
_KEY = re.compile(r"[0-9a-f]{64}")


# --------------------------------------------------------------------------- where


def cache_dir() -> Path:
    """The cache folder (see the module docstring); it need not exist yet."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env).expanduser()
    try:
        import platformdirs
    except ImportError:
        return default_cache_dir()
    return Path(platformdirs.user_cache_dir("stlc", appauthor=False))


def default_cache_dir() -> Path:
    """The user's cache folder as platformdirs chooses it, for when platformdirs is not
    installed (it is an optional import: one function of it is not worth a dependency)."""
    home = Path.home()
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(home / "AppData" / "Local")
        return Path(base) / "stlc" / "Cache"
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "stlc"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else home / ".cache"
    return base / "stlc"


_UNITS = {"": 1, "b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "kib": 2**10, "mib": 2**20,
          "gib": 2**30}


def size_limit() -> int:
    """``$STLC_CACHE_SIZE`` in bytes (``500MB``, ``2GiB``, ``1e9``), default 1 GiB."""
    text = os.environ.get(ENV_SIZE)
    if not text:
        return DEFAULT_LIMIT
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    if not m or m.group(2).lower() not in _UNITS or not math.isfinite(float(m.group(1))):
        raise UsageError(f"bad {ENV_SIZE}={text!r}", hint="e.g. 500MB, 2GiB or a number of bytes")
    return int(float(m.group(1)) * _UNITS[m.group(2).lower()])


# --------------------------------------------------------------------------- keys


_FINGERPRINT: str | None = None
_FP_LOCK = threading.Lock()


def code_fingerprint() -> str:
    """SHA-256 of stlc's version, of every ``.py`` file of the installed package, and of the
    versions of Python and of the libraries that compute cached values (once per process)."""
    global _FINGERPRINT
    with _FP_LOCK:
        if _FINGERPRINT is None:
            from importlib.metadata import PackageNotFoundError, version

            from ._version import __version__

            h = hashlib.sha256()
            h.update(f"stlc {__version__}\npython {sys.version}\n".encode())
            for lib in ("numpy", "scipy", "sympy", "lark"):
                try:
                    v = version(lib)
                except PackageNotFoundError:
                    v = "absent"
                h.update(f"{lib} {v}\n".encode())
            pkg = Path(__file__).resolve().parent
            for p in sorted(pkg.rglob("*.py")):
                h.update(p.relative_to(pkg).as_posix().encode() + b"\0")
                h.update(hashlib.sha256(p.read_bytes()).digest())
            _FINGERPRINT = h.hexdigest()
        return _FINGERPRINT


def canonical(obj: Any) -> Any:
    """``obj`` as plain JSON values, exactly: tuples as lists, numpy arrays as dtype, shape and
    the hex of their bytes, numpy scalars as Python numbers; floats keep every bit (JSON writes
    ``repr``).  Anything else is a :class:`TypeError` (a key must be made of data)."""
    import numpy as np

    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        # -0.0 and 0.0 differ; NaN and the infinities have no JSON number
        return obj if math.isfinite(obj) and obj != 0.0 else {"float": obj.hex()}
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        if a.dtype.hasobject:
            raise TypeError("an object array cannot be part of a cache key")
        return {"array": a.dtype.str, "shape": list(a.shape), "hex": a.tobytes().hex()}
    if isinstance(obj, np.generic):
        return canonical(obj.item())
    if isinstance(obj, (list, tuple)):
        return [canonical(x) for x in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("cache key dictionaries need string keys")
        return {k: canonical(v) for k, v in obj.items()}
    raise TypeError(f"a {type(obj).__name__} cannot be part of a cache key")


def key(kind: str, *parts: Any) -> str:
    """The entry key of ``parts`` (any :func:`canonical` data) for ``kind``, with the code
    fingerprint: 64 hex digits."""
    text = json.dumps({"kind": kind, "code": code_fingerprint(), "parts": canonical(list(parts))},
                      sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# --------------------------------------------------------------------------- pickles


#: what a cached pickle may build: numpy's array machinery and stlc's own classes
_NUMPY_NAMES = {"_reconstruct", "scalar", "_frombuffer", "dtype", "ndarray"}
_BUILTINS = {"complex", "frozenset", "set", "slice", "range", "bytearray"}


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, load_id: Callable[[Any], Any] | None):
        super().__init__(file)
        self._load_id = load_id

    def find_class(self, module: str, name: str):
        root = module.split(".", 1)[0]
        if root == "numpy" and name in _NUMPY_NAMES:
            return super().find_class(module, name)
        if module == "builtins" and name in _BUILTINS:
            return super().find_class(module, name)
        if module == "collections" and name == "OrderedDict":
            return super().find_class(module, name)
        if root == "stlc":
            obj = super().find_class(module, name)
            if isinstance(obj, type):
                return obj
        raise pickle.UnpicklingError(f"a cached entry may not build {module}.{name}")

    def persistent_load(self, pid):
        if self._load_id is None:
            raise pickle.UnpicklingError("a persistent id without a resolver")
        return self._load_id(pid)


class _Pickler(pickle.Pickler):
    def __init__(self, file, dump_id: Callable[[Any], Any] | None):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._dump_id = dump_id

    def persistent_id(self, obj):
        return None if self._dump_id is None else self._dump_id(obj)


# --------------------------------------------------------------------------- the store


class Store:
    """One cache folder (see the module docstring).  Every method is safe to call from several
    threads and processes at once; none raises on a damaged or missing entry."""

    def __init__(self, root: Path | str, limit: int | None = None) -> None:
        self.root = Path(root)
        self.folder = self.root / f"v{LAYOUT}"
        self.limit = size_limit() if limit is None else int(limit)
        self.hits = 0
        self.misses = 0

    # -- files

    def path(self, kind: str, key: str) -> Path:
        if not _KIND.fullmatch(kind) or not _KEY.fullmatch(key):
            raise ValueError(f"bad cache entry name {kind!r}-{key!r}")
        return self.folder / f"{kind}-{key}"

    def get(self, kind: str, key: str) -> bytes | None:
        """The payload of entry ``kind-key``, or None (missing, or damaged: then deleted)."""
        p = self.path(kind, key)
        try:
            with open(p, "rb") as fh:
                data = fh.read()
        except OSError:
            self.misses += 1
            return None
        payload = _unpack(data, kind, key)
        if payload is None:
            _unlink(p)
            self.misses += 1
            return None
        try:
            os.utime(p)          # least recently used goes first
        except OSError:
            pass
        self.hits += 1
        return payload

    def put(self, kind: str, key: str, payload: bytes) -> bool:
        """Write entry ``kind-key`` atomically (False if it cannot be written or is larger than
        the size limit), then evict beyond the limit."""
        p = self.path(kind, key)
        header = json.dumps({"kind": kind, "key": key, "size": len(payload),
                             "sha256": hashlib.sha256(payload).hexdigest()}).encode()
        data = _MAGIC + header + b"\n" + payload
        if len(data) > self.limit:
            return False
        try:
            _make_folder(self.folder)
            fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, dir=self.folder)
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                os.replace(tmp, p)
            except BaseException:
                _unlink(Path(tmp))
                raise
        except OSError:
            return False
        self.evict()
        return True

    def evict(self) -> int:
        """Delete the least recently used entries until the folder is within the limit, and
        temporary files older than an hour (a writer that died); returns the number deleted."""
        entries = []
        now = time.time()
        removed = 0
        try:
            it = list(os.scandir(self.folder))
        except OSError:
            return 0
        for e in it:
            try:
                st = e.stat()
            except OSError:
                continue
            if e.name.startswith(_TMP_PREFIX):
                if now - st.st_mtime > 3600:
                    removed += _unlink(Path(e.path))
                continue
            entries.append((st.st_mtime, e.name, st.st_size, e.path))
        total = sum(s for _, _, s, _ in entries)
        for _, _, size, path in sorted(entries):
            if total <= self.limit:
                break
            removed += _unlink(Path(path))
            total -= size
        return removed

    def clear(self) -> int:
        """Delete every entry (and temporary file) of this layout; returns how many."""
        n = 0
        try:
            for e in os.scandir(self.folder):
                n += _unlink(Path(e.path))
        except OSError:
            pass
        return n

    def entries(self) -> list[tuple[str, int]]:
        """(name, bytes) of every entry."""
        out = []
        try:
            for e in os.scandir(self.folder):
                if not e.name.startswith(_TMP_PREFIX):
                    try:
                        out.append((e.name, e.stat().st_size))
                    except OSError:
                        pass
        except OSError:
            pass
        return sorted(out)

    # -- formats

    def get_json(self, kind: str, key: str) -> Any:
        data = self.get(kind, key)
        if data is None:
            return None
        try:
            return json.loads(data.decode("utf-8"))
        except ValueError:
            _unlink(self.path(kind, key))
            return None

    def put_json(self, kind: str, key: str, value: Any) -> bool:
        return self.put(kind, key, json.dumps(value, separators=(",", ":")).encode("utf-8"))

    def get_pickle(self, kind: str, key: str, load_id: Callable[[Any], Any] | None = None) -> Any:
        """The value of a pickled entry (see :class:`_Unpickler`), or None.  ``load_id`` maps
        each persistent id written by :meth:`put_pickle`'s ``dump_id`` back to an object."""
        data = self.get(kind, key)
        if data is None:
            return None
        try:
            return _Unpickler(io.BytesIO(data), load_id).load()
        except Exception:  # noqa: BLE001 - any failure to load means the entry is unusable
            _unlink(self.path(kind, key))
            return None

    def put_pickle(self, kind: str, key: str, value: Any,
                   dump_id: Callable[[Any], Any] | None = None) -> bool:
        """Pickle ``value`` (``dump_id(obj)`` may name an object instead of pickling it, e.g.
        the task of the run); False if it cannot be pickled or written."""
        buf = io.BytesIO()
        try:
            _Pickler(buf, dump_id).dump(value)
        except Exception:  # noqa: BLE001 - an unpicklable value is simply not cached
            return False
        return self.put(kind, key, buf.getvalue())


def _unpack(data: bytes, kind: str, key: str) -> bytes | None:
    if not data.startswith(_MAGIC):
        return None
    nl = data.find(b"\n", len(_MAGIC))
    if nl < 0:
        return None
    try:
        head = json.loads(data[len(_MAGIC):nl].decode("utf-8"))
    except ValueError:
        return None
    payload = data[nl + 1:]
    if not isinstance(head, dict) or head.get("kind") != kind or head.get("key") != key \
            or head.get("size") != len(payload) \
            or head.get("sha256") != hashlib.sha256(payload).hexdigest():
        return None
    return payload


def _unlink(p: Path) -> int:
    try:
        p.unlink()
        return 1
    except OSError:
        return 0


def _make_folder(folder: Path) -> None:
    """Create the layout folder and the cache root, each ``0700`` if this creates it (a folder
    that exists already keeps its mode: :func:`_untrusted` decides whether to use it)."""
    if folder.is_dir():
        return
    root = folder.parent
    root.parent.mkdir(parents=True, exist_ok=True)
    for p in (root, folder):
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass


def _untrusted(folder: Path) -> str | None:
    """Why entries of ``folder`` (and its parent, the cache root) must not be read, or None."""
    if os.name != "posix":
        return None
    for p in (folder.parent, folder):
        try:
            st = p.stat()
        except FileNotFoundError:
            continue
        except OSError as exc:
            return f"cannot inspect {p}: {exc.strerror}"
        if st.st_uid != os.getuid():
            return f"{p} belongs to another user"
        if st.st_mode & 0o022:
            return f"{p} is writable by other users"
    return None


_WARNED: set[str] = set()


def open_store(enabled: bool = True) -> Store | None:
    """The store of :func:`cache_dir`, or None when ``enabled`` is False or the folder cannot be
    trusted (said once per process on stderr)."""
    if not enabled:
        return None
    root = cache_dir()
    store = Store(root)
    why = _untrusted(store.folder)
    if why is not None:
        if why not in _WARNED:
            _WARNED.add(why)
            sys.stderr.write(f"stlc: warning: not using the cache: {why} "
                             f"(set {ENV_DIR} to a folder of your own, or pass --no-cache)\n")
        return None
    return store


__all__ = ["Store", "open_store", "cache_dir", "key", "canonical", "code_fingerprint", "size_limit",
           "ENV_DIR", "ENV_SIZE", "LAYOUT"]
