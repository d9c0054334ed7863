"""Outputs: checked before the work, written at the end (all or none), never over an input.

A command that writes files builds an :class:`OutputPlan` *before* it computes anything:

* each destination is checked at once: its folder exists and is writable, it is not a folder,
  it is not one of the run's inputs (``os.path.samefile`` on every input that exists: the
  spec, the model file, a Python model's source, traces, a certificate), two options do not
  name the same file, and at most one of them is ``-`` (standard output);
* at the end, :meth:`OutputPlan.commit` writes every output or none: regular files go through
  temporary files in the destination's folder, all prepared first and then moved into place
  with ``os.replace`` (a reader never sees a half-written file; a failure before the moves
  leaves every old file intact); character devices and FIFOs (``/dev/null``, ``/dev/stdout``,
  a pipe) are written directly, never replaced; ``-`` is standard output.

New files get the permissions the user's umask gives (``0o666 & ~umask``); a replaced file
keeps its mode.  On Linux the temporary file is anonymous (``O_TMPFILE``) until the moment it
is moved into place, so a killed run leaves no stray file behind.

:func:`write_atomic` and :func:`write_json` write one output the same way, for callers
outside a plan.
"""

from __future__ import annotations

import json
import os
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .errors import UsageError, printable

STDOUT = "-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _kind(path: Path) -> str:
    """``missing``, ``file``, ``device`` (character device or FIFO: written directly) or ``dir``."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "missing"
    except OSError:
        return "missing"
    if stat.S_ISDIR(st.st_mode):
        return "dir"
    if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
        return "device"
    return "file"


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when ``a`` and ``b`` name one file (``samefile`` when both exist, else the resolved
    paths).  Never raises."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):
        return False


def _input_paths(inputs: Iterable[Any]) -> list[str]:
    out = []
    for p in inputs:
        if p is None:
            continue
        s = os.fspath(p) if isinstance(p, (str, os.PathLike)) else None
        if not s or s == STDOUT:
            continue
        out.append(s)
    return out


@dataclass
class _Output:
    option: str
    dest: str
    kind: str            # stdout | device | file
    target: Path | None  # the regular file written (symlinks resolved)


class OutputPlan:
    """The outputs of one command (see the module docstring).  ``announce`` receives one line
    per file written (``wrote PATH``); the CLI prints them on standard error."""

    def __init__(self, inputs: Iterable[Any] = (), *, announce: Callable[[str], None] | None = None) -> None:
        self._inputs: list[str] = _input_paths(inputs)
        self._outputs: dict[str, _Output] = {}
        self.announce = announce

    # ------------------------------------------------------------------ checks
    def add(self, option: str, dest: str | os.PathLike | None) -> None:
        """Check one destination now (a :class:`UsageError` names the option)."""
        if dest is None or dest == "":
            return
        dest = os.fspath(dest)
        if dest == STDOUT:
            if any(o.kind == "stdout" for o in self._outputs.values()):
                raise UsageError(f"--{option} -: only one output can go to standard output",
                                 hint="give the other outputs file names")
            self._outputs[option] = _Output(option, dest, "stdout", None)
            return
        path = Path(dest)
        kind = _kind(path)
        if kind == "dir":
            raise UsageError(f"--{option} '{dest}' is a folder", hint="give a file name")
        if kind == "device":
            self._outputs[option] = _Output(option, dest, "device", None)
            return
        target = Path(os.path.realpath(path))
        folder = target.parent
        if not folder.is_dir():
            raise UsageError(f"cannot write --{option} '{dest}': folder '{path.parent}' does not exist",
                             hint="create the folder first, or choose another path")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise UsageError(f"cannot write --{option} '{dest}': folder '{path.parent}' is not writable",
                             hint="choose a folder you can write to")
        if kind == "file" and not os.access(target, os.W_OK):
            raise UsageError(f"cannot write --{option} '{dest}': the file is not writable")
        for other in self._outputs.values():
            if other.target is not None and same_file(other.target, target):
                raise UsageError(f"--{option} and --{other.option} name the same file '{dest}'",
                                 hint="give each output its own path")
        self._check_not_input(option, dest, target)
        self._outputs[option] = _Output(option, dest, "file", target)

    def _check_not_input(self, option: str, dest: str, target: Path) -> None:
        for p in self._inputs:
            if same_file(p, target):
                raise UsageError(f"refusing to overwrite the input file '{p}' (--{option})",
                                 hint="choose a different output path; stlc never replaces its inputs")

    def add_inputs(self, inputs: Iterable[Any]) -> None:
        """More inputs, known once a spec's model line is resolved: every output planned so far
        is checked against them too."""
        new = _input_paths(inputs)
        self._inputs.extend(new)
        for o in self._outputs.values():
            if o.target is not None:
                for p in new:
                    if same_file(p, o.target):
                        raise UsageError(f"refusing to overwrite the input file '{p}' (--{o.option})",
                                         hint="choose a different output path; stlc never replaces its inputs")

    def __contains__(self, option: str) -> bool:
        return option in self._outputs

    def dest(self, option: str) -> str | None:
        o = self._outputs.get(option)
        return None if o is None else o.dest

    @property
    def to_stdout(self) -> bool:
        return any(o.kind == "stdout" for o in self._outputs.values())

    # ------------------------------------------------------------------ writing
    def commit(self, contents: Mapping[str, str | bytes]) -> None:
        """Write every planned output whose content is given: all regular files are prepared as
        temporary files first; only when all are ready are they moved into place, then devices
        and standard output are written."""
        unknown = set(contents) - set(self._outputs)
        if unknown:
            raise ValueError(f"outputs not planned: {sorted(unknown)}")
        staged: list[tuple[_Output, _Staged]] = []
        try:
            for option, data in contents.items():
                o = self._outputs[option]
                if o.kind == "file":
                    staged.append((o, _stage(o.target, data)))
            for o, st in staged:
                st.move_into_place(o.target)
        finally:
            for _, st in staged:
                st.discard()
        for option, data in contents.items():
            o = self._outputs[option]
            if o.kind == "device":
                _write_direct(o.dest, data)
            elif o.kind == "stdout":
                _write_stdout(data)
        if self.announce:
            for option in contents:
                o = self._outputs[option]
                if o.kind == "file":
                    self.announce(printable(f"wrote {o.dest}"))


class _Staged:
    """A temporary file in the destination's folder holding the new content."""

    def __init__(self, fd: int | None, name: str | None, raw: bytes, mode: int) -> None:
        self.fd = fd          # an anonymous O_TMPFILE descriptor, linked at the last moment
        self.name = name      # or a named temporary file
        self.raw = raw
        self.mode = mode
        self.done = False

    def move_into_place(self, target: Path) -> None:
        if self.fd is not None:
            tmp = _unique_name(target)
            try:
                os.link(f"/proc/self/fd/{self.fd}", tmp)
            except OSError:        # no /proc, or a file system that refuses: a named file
                fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
                try:
                    os.fchmod(fd, self.mode)
                    _write_all(fd, self.raw)
                finally:
                    os.close(fd)
            self.name = tmp
        os.replace(self.name, target)
        self.done = True

    def discard(self) -> None:
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = None
        if self.name is not None and not self.done:
            try:
                os.unlink(self.name)
            except OSError:
                pass


def _unique_name(target: Path) -> str:
    return str(target.parent / f".{target.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")


def _mode_for(target: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return 0o666 & ~_umask()


def _stage(target: Path, data: str | bytes) -> _Staged:
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    mode = _mode_for(target)
    fd = None
    if hasattr(os, "O_TMPFILE") and sys.platform.startswith("linux"):
        try:
            fd = os.open(target.parent, os.O_TMPFILE | os.O_WRONLY, mode)
        except OSError:
            fd = None
    if fd is not None:
        st = _Staged(fd, None, raw, mode)
        try:
            os.fchmod(fd, mode)     # O_TMPFILE's mode argument is filtered by the umask too
            _write_all(fd, raw)
        except BaseException:
            st.discard()
            raise
        return st
    fd2, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    st = _Staged(None, name, raw, mode)
    try:
        os.fchmod(fd2, mode)
        _write_all(fd2, raw)
    except BaseException:
        st.discard()
        raise
    finally:
        os.close(fd2)
    return st


def _write_all(fd: int, raw: bytes) -> None:
    view = memoryview(raw)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    try:
        os.fsync(fd)
    except OSError:
        pass


def _write_direct(dest: str, data: str | bytes) -> None:
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    with open(dest, "wb", buffering=0) as fh:
        fh.write(raw)


def _write_stdout(data: str | bytes) -> None:
    if isinstance(data, bytes):
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
    else:
        sys.stdout.write(data)
        sys.stdout.flush()


def write_atomic(path: str | os.PathLike, data: str | bytes, *, inputs: Iterable[str | os.PathLike] = (),
                 option: str = "output") -> None:
    """Write one output as an :class:`OutputPlan` would: checked, then atomic for a regular file,
    direct for a device or FIFO, standard output for ``-``; never over one of ``inputs``."""
    plan = OutputPlan(inputs)
    plan.add(option, path)
    plan.commit({option: data})


def dumps_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys off (schema order matters to readers), NaN forbidden."""
    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def write_json(dest: str, obj: Any, *, inputs: Iterable[str | os.PathLike] = ()) -> None:
    """Write JSON to a path, or to stdout when ``dest`` is ``-``."""
    write_atomic(dest, dumps_json(obj), inputs=inputs, option="json")
