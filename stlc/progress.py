"""Progress of long work on stderr: a live line on a terminal, one line per stage in a log.

:class:`Progress` is the small object that the stages' callbacks talk to; it imports nothing
beyond the standard library, and the stages know nothing of it:

* ``progress(message)`` (``say`` of :func:`stlc.pipeline.run_check`,
  :func:`stlc.certify.certify_task` and :func:`stlc.validate.falsify`) calls
  :meth:`Progress.say`, which reads the message by its form:

  - ``"conjunct 2/3: G[0, 2] mu2"`` — a word, ``i/n``, optional detail: step i of n *within*
    the current stage (its own line, labelled ``stage: message``);
  - ``"greedy: δ = 0.36 violated ..."`` — one word and a colon: a detail of the current step
    (shown on the live line, and the last one on the step's final line);
  - anything else — a new stage (``"bounds"``, ``"Monte Carlo: 1000 trials at δ = 0.2"``);

* ``progress(done, total)`` (:func:`stlc.validate.validate`) is :meth:`Progress.count`, or a
  callable from :meth:`Progress.counter` that names the unit (``trials``): the live line shows
  ``done/total``, the percentage and an estimate of the time left, ``t·(total − done)/done``;
* :meth:`Progress.note` prints a line at once (``certifying first ...``).

On a terminal (``live``) the current step is one line redrawn in place (``\\r``, cleared with
``ESC[K``, cut to the terminal's width) with its elapsed time, refreshed by a daemon thread every
``tick`` seconds even when no callback fires; a finished step leaves its final line.  Elsewhere
(a CI log) each step prints one line when it ends, ``prog: label — 12.3 s``, plus a line every
``heartbeat`` seconds while a counted step runs, and ``prog: done in 34.2 s`` at the end.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import threading
import time
from typing import Callable, TextIO

_STEP_RE = re.compile(r"^(?P<what>[A-Za-z][\w -]*?) (?P<i>\d+)/(?P<n>\d+)(?:$|[:\s])")
_DETAIL_RE = re.compile(r"^[A-Za-z_][\w-]*: ")


def format_seconds(t: float) -> str:
    """``0.42 s``, ``12.3 s``, ``2 min 05 s``."""
    if t < 60:
        return f"{t:.2f} s" if t < 1 else f"{t:.1f} s"
    m, s = divmod(int(round(t)), 60)
    return f"{m} min {s:02d} s"


class _Step:
    __slots__ = ("label", "t0", "done", "total", "unit", "detail", "last_beat")

    def __init__(self, label: str, t0: float) -> None:
        self.label = label
        self.t0 = t0
        self.done: int | None = None
        self.total: int | None = None
        self.unit = ""
        self.detail = ""
        self.last_beat = t0


class Progress:
    """Reports the stages of a long command (module docstring).  Use as a context manager, or
    call :meth:`close`; ``live=None`` means "is ``stream`` a terminal"."""

    def __init__(self, prog: str, stream: TextIO | None = None, *, live: bool | None = None,
                 clock: Callable[[], float] = time.monotonic, tick: float = 0.25,
                 heartbeat: float = 10.0, width: int | None = None, budget_s: float | None = None) -> None:
        self.prog = prog
        self.stream = stream if stream is not None else sys.stderr
        if live is None:
            isatty = getattr(self.stream, "isatty", None)
            live = bool(isatty and isatty())
        self.live = live
        self.clock = clock
        self.tick = tick
        self.heartbeat = heartbeat
        self.width = width
        self.budget_s = budget_s
        self.t_start = clock()
        self._stage: _Step | None = None
        self._sub: _Step | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._shown = False          # a live line is on the screen
        self._closed = False

    # ------------------------------------------------------------------ the callbacks' protocol
    def __call__(self, message: str) -> None:
        self.say(message)

    def say(self, message: str) -> None:
        """A ``progress(message)`` callback: a step within the stage, a detail, or a new stage."""
        message = " ".join(str(message).split())
        m = _STEP_RE.match(message)
        with self._lock:
            if m and self._stage is not None:
                self.step(message)
            elif _DETAIL_RE.match(message) and self._stage is not None:
                (self._sub or self._stage).detail = message
                self._draw()
            else:
                self.stage(message)

    def stage(self, name: str) -> None:
        """End the current stage (and its step) and start ``name``."""
        with self._lock:
            self._finish_sub()
            if self._stage is not None:
                self._final(self._stage)
            self._stage = _Step(name, self.clock())
            self._start_ticker()
            self._draw()

    def step(self, name: str) -> None:
        """End the current step of the stage and start ``name`` within it."""
        with self._lock:
            if self._stage is None:
                self.stage(name)
                return
            self._finish_sub()
            self._sub = _Step(f"{self._stage.label}: {name}", self.clock())
            self._draw()

    def count(self, done: int, total: int, unit: str = "") -> None:
        """A ``progress(done, total)`` callback for the current step."""
        with self._lock:
            cur = self._current()
            if cur is None:
                cur = self._stage = _Step(unit or "working", self.clock())
                self._start_ticker()
            cur.done, cur.total = int(done), int(total)
            if unit:
                cur.unit = unit
            if self.live:
                self._draw()
            else:
                now = self.clock()
                if now - cur.last_beat >= self.heartbeat and cur.done < cur.total:
                    cur.last_beat = now
                    self._write_line(f"{self.prog}: {cur.label}: {self._counts(cur, now)}")

    def counter(self, unit: str) -> Callable[[int, int], None]:
        """``progress(done, total)`` for a stage that counts ``unit`` (e.g. ``trials``)."""
        return lambda done, total: self.count(done, total, unit)

    def note(self, message: str) -> None:
        """Print ``prog: message`` now, above the live line."""
        with self._lock:
            self._write_line(f"{self.prog}: {message}")
            self._draw()

    def close(self, ok: bool = True, *, silent: bool = False) -> None:
        """End the last stage; ``ok=False`` (an interrupt, an internal error) marks it
        ``stopped``; ``silent`` only clears the live line (an input error speaks for itself)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            if silent:
                if self.live and self._shown:
                    self.stream.write("\r\x1b[K")
                    self.stream.flush()
                    self._shown = False
                return
            suffix = "" if ok else ", stopped"
            self._finish_sub(suffix)
            if self._stage is not None:
                self._final(self._stage, suffix)
                self._stage = None
            if ok:
                self._write_line(f"{self.prog}: done in {format_seconds(self.clock() - self.t_start)}")

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        from .errors import StlcError

        input_error = exc_type is not None and issubclass(exc_type, StlcError) and exc.exit_code == 2
        self.close(ok=exc_type is None, silent=input_error)

    # ------------------------------------------------------------------ drawing
    def _current(self) -> _Step | None:
        return self._sub or self._stage

    def _counts(self, s: _Step, now: float) -> str:
        if s.done is None or not s.total:
            return ""
        el = now - s.t0
        out = f"{s.done}/{s.total}{' ' + s.unit if s.unit else ''} ({100.0 * s.done / s.total:.0f} %)"
        if 0 < s.done < s.total and el > 0:
            out += f", ~{format_seconds(el * (s.total - s.done) / s.done)} left"
        return out

    def _text(self, s: _Step, now: float, *, final: bool, suffix: str = "") -> str:
        el = format_seconds(now - s.t0)
        parts = [self._counts(s, now)] if s.done is not None and not final else []
        if final and s.done is not None:
            parts = [f"{s.done}/{s.total}{' ' + s.unit if s.unit else ''}"]
        if s.detail:
            parts.append(("last: " if final else "") + s.detail)
        extra = "; ".join(p for p in parts if p)
        if final:
            return f"{self.prog}: {s.label} — {el}{suffix}" + (f"; {extra}" if extra else "")
        budget = (f" (run {format_seconds(now - self.t_start)} of its {format_seconds(self.budget_s)} budget)"
                  if self.budget_s else "")
        return f"{self.prog}: {s.label} … {el}{budget}" + (f"  {extra}" if extra else "")

    def _draw(self) -> None:
        if not self.live or self._closed:
            return
        cur = self._current()
        if cur is None:
            return
        text = self._text(cur, self.clock(), final=False)
        width = self.width or self._columns()
        if len(text) > width - 1:
            text = text[: max(1, width - 2)] + "…"
        self.stream.write("\r\x1b[K" + text)
        self.stream.flush()
        self._shown = True

    def _columns(self) -> int:
        """The width of the terminal that ``stream`` writes to (stderr, not stdout)."""
        try:
            cols = os.get_terminal_size(self.stream.fileno()).columns
        except (AttributeError, OSError, ValueError):
            cols = 0
        return cols if cols > 0 else shutil.get_terminal_size(fallback=(100, 24)).columns

    def _write_line(self, text: str) -> None:
        if self.live and self._shown:
            self.stream.write("\r\x1b[K")
            self._shown = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def _final(self, s: _Step, suffix: str = "") -> None:
        self._write_line(self._text(s, self.clock(), final=True, suffix=suffix))

    def _finish_sub(self, suffix: str = "") -> None:
        if self._sub is not None:
            self._final(self._sub, suffix)
            self._sub = None

    def _start_ticker(self) -> None:
        if not self.live or self.tick <= 0 or self._thread is not None or self._closed:
            return
        self._thread = threading.Thread(target=self._run_ticker, name="stlc-progress", daemon=True)
        self._thread.start()

    def _run_ticker(self) -> None:
        while not self._stop.wait(self.tick):
            with self._lock:
                if not self._closed:
                    self._draw()


def reporter(prog: str, *, quiet: bool = False, budget_s: float | None = None) -> Progress | None:
    """The CLI's reporter on stderr, or None with ``--quiet``."""
    return None if quiet else Progress(prog, budget_s=budget_s)
