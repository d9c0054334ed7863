"""Recorded traces: a CSV file with a header, or an ``.npz`` archive, loaded and checked.

A trace is a table of samples.  Its ``time`` column holds strictly increasing, finite times in
seconds (uniform or not); every other column is one signal, named by its header.  In a CSV::

    time,x,v,theta,dtheta
    0.00,0.0,0.0,0.10,0.0
    0.01,0.0,0.001,0.0999,-0.02
    ...

Cells are decimal numbers (surrounding spaces are ignored); blank lines and lines starting with
``#`` are skipped.  An ``.npz`` holds one 1-D array per column under the same names.

Every problem is a :class:`~stlc.errors.TraceError` that names the file and the row (for a CSV,
``file:line``, counting the header as line 1; for an ``.npz``, ``file:column[index]``): a missing
or empty file, no header, no ``time`` column, a duplicate column, a ragged row, a non-numeric
cell, NaN or infinity, time that does not strictly increase.
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import TraceError, did_you_mean

__all__ = ["Trace", "load_trace", "TIME"]

#: the name of the time column
TIME = "time"


@dataclass(frozen=True, eq=False)
class Trace:
    """One recorded trace: ``times`` (T,), ``columns`` name → (T,) array (``time`` excluded),
    and the ``path`` it came from (``"<arrays>"`` for in-memory data).  Arrays are read-only."""

    times: NDArray[np.float64]
    columns: dict[str, NDArray[np.float64]]
    path: str = "<arrays>"

    @property
    def duration(self) -> float:
        """t_{T-1} − t_0 in seconds."""
        return float(self.times[-1] - self.times[0])

    def __len__(self) -> int:
        return int(self.times.size)

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, ArrayLike], *, source: str = "<arrays>") -> "Trace":
        """A checked trace from a mapping with a ``"time"`` key and one 1-D array per column."""
        cols: dict[str, NDArray] = {}
        for key, value in arrays.items():
            name = str(key)
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise TraceError(f"column '{name}' is not numeric", where=source) from None
            if arr.ndim != 1:
                raise TraceError(f"column '{name}' must be one-dimensional, got shape {arr.shape}",
                                 where=source)
            cols[name] = arr
        return _checked(cols, lambda name, i: f"{source}:{name}[{i}]", source)


def _checked(cols: dict[str, NDArray], where: Callable[[str, int], str], source: str) -> Trace:
    """Validate columns (all 1-D float arrays) and build the Trace."""
    if TIME not in cols:
        raise TraceError(f"the trace has no '{TIME}' column", where=source,
                         hint=did_you_mean(TIME, cols, what="columns"))
    t = cols[TIME]
    n = t.size
    if n == 0:
        raise TraceError("the trace has no samples", where=source)
    for name, arr in cols.items():
        if arr.size != n:
            raise TraceError(f"column '{name}' has {arr.size} samples but '{TIME}' has {n}",
                             where=source, hint="every column needs one value per sample")
    for name, arr in cols.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise TraceError(f"{_nonfinite(arr[i])} in column '{name}'", where=where(name, i),
                             hint="a trace must hold finite numbers only")
    steps = np.diff(t)
    if n > 1 and not np.all(steps > 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise TraceError(f"time does not strictly increase: {t[i]:g} after {t[i - 1]:g}",
                         where=where(TIME, i), hint="samples must be in time order, without repeats")
    times = t.copy()
    times.setflags(write=False)
    columns: dict[str, NDArray] = {}
    for name, arr in cols.items():
        if name == TIME:
            continue
        a = arr.copy()
        a.setflags(write=False)
        columns[name] = a
    return Trace(times, columns, source)


def _nonfinite(v: float) -> str:
    return "NaN" if np.isnan(v) else ("+inf" if v > 0 else "-inf")


#: a CSV cell costs about this many bytes of memory per byte of text while it is parsed
CSV_BYTES_PER_BYTE = 12


def load_trace(path: str | os.PathLike) -> Trace:
    """Read and check a trace from a ``.csv`` (or any text) file or an ``.npz`` archive.

    The memory a file needs is estimated before it is read (from its size for a CSV, from the
    array headers of an ``.npz``, without decompressing anything) and checked against
    ``STLC_MEMORY_BUDGET`` (:func:`stlc.parallel.memory_budget`): a zip bomb or a huge sparse
    file is refused with the estimate."""
    from .parallel import memory_budget

    p = Path(path)
    src = str(path)
    if not p.exists():
        raise TraceError(f"trace file '{src}' does not exist", where=src, hint="check the path")
    if p.is_dir():
        raise TraceError(f"'{src}' is a folder, not a trace file", where=src)
    if not p.is_file():
        raise TraceError(f"'{src}' is not a regular file", where=src, hint="give the path of a CSV or .npz file")
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise TraceError(f"cannot read '{src}': {exc.strerror}", where=src) from None
    budget = memory_budget()
    if head[:6] == b"\x93NUMPY":
        raise TraceError("this is a single .npy array, not an .npz archive of named columns", where=src,
                         hint="save the trace with numpy.savez(path, time=t, x=x, ...)")
    if p.suffix.lower() == ".npz" or head[:4] == b"PK\x03\x04":
        return _load_npz_file(p, src, budget)
    if size * CSV_BYTES_PER_BYTE > budget:
        raise TraceError(f"the CSV has {size:,} bytes; reading it needs about "
                         f"{size * CSV_BYTES_PER_BYTE / 2**30:.1f} GiB, more than the memory budget of "
                         f"{budget / 2**30:.1f} GiB", where=src,
                         hint="store long traces as .npz (numpy.savez), or raise STLC_MEMORY_BUDGET")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TraceError(f"cannot read '{src}': {exc.strerror}", where=src) from None
    if not data.strip():
        raise TraceError("the trace file is empty", where=src,
                         hint="a trace needs a header line (e.g. time,x,v) and one line per sample")
    return _load_csv(data, src)


def _npz_plan(p: Path, src: str, budget: int) -> None:
    """Check an .npz archive's members from their headers before anything is decompressed: every
    member is a .npy array whose declared size fits its stored size and the memory budget."""
    from numpy.lib import format as npformat

    total = 0
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            if len(infos) > 10_000:
                raise TraceError(f"the .npz archive has {len(infos):,} members", where=src,
                                 hint="a trace has one array per column")
            for info in infos:
                if info.file_size > budget:
                    raise TraceError(f"member '{info.filename}' decompresses to {info.file_size:,} bytes, "
                                     f"more than the memory budget of {budget:,}", where=src,
                                     hint="raise STLC_MEMORY_BUDGET if this is a real trace")
                with zf.open(info) as fh:
                    version = npformat.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = npformat.read_array_header_1_0(fh, max_header_size=10_000)
                    else:
                        shape, _, dtype = npformat.read_array_header_2_0(fh, max_header_size=10_000)
                count = 1
                for k in shape:
                    count *= int(k)
                need = count * dtype.itemsize
                if need > info.file_size:
                    raise TraceError(f"member '{info.filename}' claims {count:,} values of {dtype} but holds "
                                     f"only {info.file_size:,} bytes", where=src,
                                     hint="the archive is damaged or not written by numpy.savez")
                total += need
    except TraceError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise TraceError(f"not a readable .npz archive ({exc})", where=src) from None
    # the arrays, then one float64 copy of each for the checked trace
    if 2 * total > budget:
        raise TraceError(f"the .npz arrays need about {2 * total / 2**30:.1f} GiB, more than the memory budget "
                         f"of {budget / 2**30:.1f} GiB", where=src, hint="raise STLC_MEMORY_BUDGET")


def _load_npz_file(p: Path, src: str, budget: int) -> Trace:
    _npz_plan(p, src, budget)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TraceError(f"cannot read '{src}': {exc.strerror}", where=src) from None
    return _load_npz(data, src)


def _load_npz(data: bytes, src: str) -> Trace:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, AttributeError, TypeError) as exc:
        raise TraceError(f"not a readable .npz archive ({exc})", where=src) from None
    if not arrays:
        raise TraceError("the .npz archive holds no arrays", where=src)
    for key, arr in arrays.items():
        if arr.dtype.kind not in "biuf":
            raise TraceError(f"column '{key}' is not numeric (dtype {arr.dtype})", where=src)
    return Trace.from_arrays(arrays, source=src)


def _load_csv(data: bytes, src: str) -> Trace:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise TraceError("the trace file is not UTF-8 text", where=f"{src}:{line}",
                         hint="export the trace as a UTF-8 CSV") from None
    if "\x00" in text:
        raise TraceError("the trace file contains a NUL byte", where=src, hint="is this a binary file?")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in reader:
            line = reader.line_num
            if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header, header_line = [c.strip() for c in row], line
                continue
            rows.append(row)
            lines.append(line)
    except csv.Error as exc:
        raise TraceError(f"malformed CSV: {exc}", where=f"{src}:{reader.line_num}") from None
    if header is None:
        raise TraceError("the trace file is empty", where=src,
                         hint="a trace needs a header line (e.g. time,x,v) and one line per sample")
    _check_header(header, f"{src}:{header_line}")
    if not rows:
        raise TraceError("the trace has a header but no samples", where=f"{src}:{header_line}",
                         hint="add one line per sample after the header")
    width = len(header)
    for row, line in zip(rows, lines):
        if len(row) != width:
            raise TraceError(f"ragged row: {len(row)} cells, but the header has {width} columns",
                             where=f"{src}:{line}", hint="every line needs one value per column")
    try:
        # numbers are ASCII (Python's float() would also read other scripts' digits)
        table = np.array(rows, dtype=np.float64) if all(c.isascii() for r in rows for c in r) else None
    except ValueError:
        table = None
    if table is None or np.any(np.isnan(table)):
        # find the first bad cell, in file order, for the message
        for row, line in zip(rows, lines):
            for name, cell in zip(header, row):
                _cell(cell, name, f"{src}:{line}")
        table = np.array(rows, dtype=np.float64)  # pragma: no cover - _cell raised above
    cols = {name: table[:, i] for i, name in enumerate(header)}
    return _checked(cols, lambda name, i: f"{src}:{lines[i]}", src)


def _cell(cell: str, name: str, where: str) -> float:
    c = cell.strip()
    if not c:
        raise TraceError(f"empty cell in column '{name}'", where=where, hint="write a number")
    if not c.isascii():
        raise TraceError(f"non-numeric cell '{c}' in column '{name}'", where=where,
                         hint="numbers are written with the ASCII digits 0-9")
    try:
        v = float(c)
    except ValueError:
        raise TraceError(f"non-numeric cell '{c}' in column '{name}'", where=where,
                         hint="cells must be decimal numbers, e.g. 0.25 or -1.5e-3") from None
    if not np.isfinite(v):
        raise TraceError(f"{_nonfinite(v)} in column '{name}'", where=where,
                         hint="a trace must hold finite numbers only")
    return v


def _check_header(header: list[str], where: str) -> None:
    if all(_is_number(c) for c in header):
        raise TraceError("the first line is data, not a header", where=where,
                         hint=f"start the file with the column names, e.g. {TIME},x,v")
    if len(header) == 1 and any(sep in header[0] for sep in (";", "\t")):
        raise TraceError("the trace must be comma-separated", where=where,
                         hint=f"found '{header[0][:40]}'; use commas between columns")
    seen: set[str] = set()
    for i, name in enumerate(header):
        if not name:
            raise TraceError(f"column {i + 1} of the header has no name", where=where,
                             hint="name every column")
        if name in seen:
            raise TraceError(f"duplicate column '{name}' in the header", where=where,
                             hint="each column name may appear once")
        seen.add(name)
    if TIME not in seen:
        raise TraceError(f"the header has no '{TIME}' column", where=where,
                         hint=did_you_mean(TIME, header, what="columns"))


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True
