"""stlc.progress: the reporter's protocol (stages, steps within a stage, details, counts with an
estimate, notes), its two displays (a live line on a terminal, a line per stage in a log), and
its wiring in `stlc check`, `certify`, `simulate` and `falsify` (--quiet, "certifying first")."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stlc.cli import main
from stlc.progress import Progress, format_seconds, reporter

ROOT = Path(__file__).resolve().parent.parent
DECAY = (Path(__file__).parent / "data" / "models" / "decay.yaml").read_text()
TASK = "model ./decay.yaml\npredicate near = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nspec = G[0,1] near\n"


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _screen(text: str) -> list[str]:
    """What a terminal shows: per line, the text after the last carriage return (ESC[K clears)."""
    return [line.split("\r")[-1].replace("\x1b[K", "") for line in text.split("\n")]


def test_format_seconds():
    assert [format_seconds(t) for t in (0.123, 1.0, 12.34, 59.96, 61, 3725)] == \
        ["0.12 s", "1.0 s", "12.3 s", "60.0 s", "1 min 01 s", "62 min 05 s"]


def test_log_mode_one_line_per_stage_with_its_time():
    """The messages of run_check and certify_task, in their order, as a CI log shows them."""
    out, clock = io.StringIO(), Clock()
    p = Progress("stlc check", out, live=False, clock=clock)
    p("parse and compile")
    clock.t += 0.6
    p("bounds")
    p("conjunct 1/2: F[0, 2] mu1")
    clock.t += 0.9
    p("conjunct 2/2: G[0, 2] mu2")
    clock.t += 25.1
    p("Monte Carlo: 1000 trials at δ = 0.2057")
    clock.t += 1.3
    p("falsification (budget 10 s)")
    clock.t += 5.2
    p.close()
    assert out.getvalue().splitlines() == [
        "stlc check: parse and compile — 0.60 s",
        "stlc check: bounds: conjunct 1/2: F[0, 2] mu1 — 0.90 s",
        "stlc check: bounds: conjunct 2/2: G[0, 2] mu2 — 25.1 s",
        "stlc check: bounds — 26.0 s",
        "stlc check: Monte Carlo: 1000 trials at δ = 0.2057 — 1.3 s",
        "stlc check: falsification (budget 10 s) — 5.2 s",
        "stlc check: done in 33.1 s",
    ]
    assert "\r" not in out.getvalue()          # a log gets no carriage returns


def test_details_and_counts_in_log_mode():
    out, clock = io.StringIO(), Clock()
    p = Progress("stlc falsify", out, live=False, clock=clock, heartbeat=10.0)
    p("greedy adversary")
    p("greedy: δ = 0.4 violated (objective -1e-3)")
    clock.t += 1.0
    p("greedy: δ = 0.36 not violated (objective +2e-4)")
    p.stage("Monte Carlo")
    for k in range(1, 11):                     # 10 chunks, 4 s apart
        clock.t += 4.0
        p.count(100 * k, 1000, "trials")
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "stlc falsify: greedy adversary — 1.0 s; last: greedy: δ = 0.36 not violated (objective +2e-4)"
    # a heartbeat line at most every 10 s while the count runs (t = 12, 24, 36), none at the end
    assert lines[1:4] == [
        "stlc falsify: Monte Carlo: 300/1000 trials (30 %), ~28.0 s left",
        "stlc falsify: Monte Carlo: 600/1000 trials (60 %), ~16.0 s left",
        "stlc falsify: Monte Carlo: 900/1000 trials (90 %), ~4.0 s left",
    ]
    assert lines[4] == "stlc falsify: Monte Carlo — 40.0 s; 1000/1000 trials"
    assert lines[5] == "stlc falsify: done in 41.0 s"


def test_live_mode_redraws_one_line_with_counts_and_estimate():
    out, clock = io.StringIO(), Clock()
    p = Progress("stlc simulate", out, live=True, clock=clock, tick=0, width=200)
    p.stage("Monte Carlo: 1000 trials at δ = 0.2")
    clock.t += 5.0
    count = p.counter("trials")
    count(250, 1000)
    assert _screen(out.getvalue())[-1] == \
        "stlc simulate: Monte Carlo: 1000 trials at δ = 0.2 … 5.0 s  250/1000 trials (25 %), ~15.0 s left"
    p.note("simulating at the certified δ = 0.2")          # above the live line, which comes back
    assert _screen(out.getvalue())[-2:] == [
        "stlc simulate: simulating at the certified δ = 0.2",
        "stlc simulate: Monte Carlo: 1000 trials at δ = 0.2 … 5.0 s  250/1000 trials (25 %), ~15.0 s left"]
    clock.t += 15.0
    count(1000, 1000)
    p.close()
    assert _screen(out.getvalue())[-3:] == [
        "stlc simulate: Monte Carlo: 1000 trials at δ = 0.2 — 20.0 s; 1000/1000 trials",
        "stlc simulate: done in 20.0 s", ""]
    assert out.getvalue().count("\r\x1b[K") >= 4


def test_live_line_fits_the_terminal_and_shows_the_budget():
    out, clock = io.StringIO(), Clock()
    p = Progress("stlc falsify", out, live=True, clock=clock, tick=0, width=60, budget_s=20.0)
    p.stage("differential evolution")
    clock.t += 3.0
    p("differential_evolution: δ = 0.375294 not violated (objective +0.002516)")
    shown = _screen(out.getvalue())[-1]
    assert len(shown) == 59 and shown.endswith("…")
    wide = io.StringIO()
    q = Progress("stlc falsify", wide, live=True, clock=clock, tick=0, width=300, budget_s=20.0)
    q.stage("greedy adversary")
    clock.t += 2.0
    q.count(0, 0)
    assert "… 2.0 s (run 2.0 s of its 20.0 s budget)" in _screen(wide.getvalue())[-1]


def test_stopped_by_an_error_has_no_done_line():
    out, clock = io.StringIO(), Clock()
    with pytest.raises(KeyboardInterrupt):
        with Progress("stlc check", out, live=False, clock=clock) as p:
            p("bounds")
            p("conjunct 1/3: G[0, 1] p")
            clock.t += 2.0
            raise KeyboardInterrupt
    assert out.getvalue().splitlines() == ["stlc check: bounds: conjunct 1/3: G[0, 1] p — 2.0 s, stopped",
                                           "stlc check: bounds — 2.0 s, stopped"]


def test_an_input_error_only_clears_the_line():
    from stlc.errors import EXIT_INPUT, InternalError, UsageError

    for live in (False, True):
        out = io.StringIO()
        with pytest.raises(UsageError):
            with Progress("stlc check", out, live=live, tick=0) as p:
                p("parse and compile")
                raise UsageError("bad input")
        assert _screen(out.getvalue())[-1] == "" and "stopped" not in out.getvalue()
        assert UsageError("x").exit_code == EXIT_INPUT
    out = io.StringIO()
    with pytest.raises(InternalError):          # a bug is not the user's input: say where it stopped
        with Progress("stlc check", out, live=False) as p:
            p("bounds")
            raise InternalError("bug")
    assert out.getvalue().startswith("stlc check: bounds — ") and ", stopped" in out.getvalue()


def test_ticker_redraws_without_callbacks():
    """On a terminal the elapsed time moves even while a stage reports nothing."""
    out = io.StringIO()
    p = Progress("stlc check", out, live=True, tick=0.01, width=200)
    p.stage("bounds")
    deadline = time.monotonic() + 10.0
    while out.getvalue().count("\r") < 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    p.close()
    assert out.getvalue().count("\r") >= 5
    assert not p._thread.is_alive()


def test_reporter_quiet():
    assert reporter("stlc check", quiet=True) is None
    assert isinstance(reporter("stlc check"), Progress)


# --------------------------------------------------------------------------- CLI wiring


@pytest.fixture()
def decay_spec(tmp_path, monkeypatch):
    (tmp_path / "decay.yaml").write_text(DECAY)
    (tmp_path / "task.stl").write_text(TASK)
    monkeypatch.chdir(tmp_path)
    return "task.stl"


def _stage_lines(err: str, prog: str) -> list[str]:
    return [re.sub(r" — [0-9.]+ s", " — T", l) for l in err.splitlines() if l.startswith(prog + ":")]


@pytest.mark.slow  # two whole checks (~2 s idle); the ticker and simulate's first line stay fast
def test_check_logs_a_line_per_stage_and_quiet_silences_it(decay_spec, capsys):
    assert main(["check", decay_spec, "--trials", "20", "--falsify-budget", "0.5"]) == 0
    out, err = capsys.readouterr()
    lines = _stage_lines(err, "stlc check")
    assert lines[:3] == ["stlc check: parse and compile — T", "stlc check: bounds: conjunct 1/1: G[0, 1] near — T",
                         "stlc check: bounds — T"]
    assert re.fullmatch(r"stlc check: Monte Carlo: 20 trials at δ = [0-9.]+ — T", lines[3])
    assert lines[4] == "stlc check: falsification (30,000 simulations at most, time cap 0.5 s) — T"
    assert re.fullmatch(r"stlc check: done in [0-9.]+ s", lines[5]) and len(lines) == 6
    assert "CERTIFIED" in out                  # the summary still goes to stdout
    assert main(["check", decay_spec, "--trials", "20", "--falsify-budget", "0.5", "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")


@pytest.mark.slow
def test_certify_and_falsify_report_progress(decay_spec, capsys):
    assert main(["certify", decay_spec]) == 0
    assert _stage_lines(capsys.readouterr().err, "stlc certify")[-2] == "stlc certify: bounds — T"
    assert main(["falsify", decay_spec, "--falsify-budget", "1"]) == 0
    lines = _stage_lines(capsys.readouterr().err, "stlc falsify")
    assert lines[:2] == ["stlc falsify: parse and compile — T", "stlc falsify: nominal runs — T"]
    assert any(l.startswith("stlc falsify: optimal-control adversary") for l in lines)
    assert any(l.startswith("stlc falsify: greedy adversary — T") for l in lines)
    assert main(["falsify", decay_spec, "--falsify-budget", "1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_simulate_says_it_certifies_first(decay_spec, capsys):
    assert main(["simulate", decay_spec, "--trials", "50"]) == 0
    lines = _stage_lines(capsys.readouterr().err, "stlc simulate")
    assert lines[1] == ("stlc simulate: no --delta given: certifying first (the bounds of `stlc check`), "
                        "to simulate at the certified δ; pass --delta D to skip this")
    assert lines[3] == "stlc simulate: bounds — T"
    assert re.fullmatch(r"stlc simulate: simulating at the certified δ = [0-9.]+", lines[4])
    assert re.fullmatch(r"stlc simulate: Monte Carlo: 50 trials at δ = [0-9.]+ — T; 50/50 trials", lines[5])
    assert main(["simulate", decay_spec, "--trials", "50", "--delta", "0.5"]) == 0
    err = capsys.readouterr().err
    assert "certifying first" not in err and "bounds" not in err
    assert "stlc simulate: Monte Carlo: 50 trials at δ = 0.5 — " in err


@pytest.mark.slow  # `stlc simulate` in a subprocess on a pseudo-terminal (~1.5 s idle)
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_live_line_on_a_real_terminal(tmp_path):
    """stderr is a pty: the line is redrawn in place (CR + ESC[K) with the trial count, and every
    finished stage keeps its line."""
    import select

    (tmp_path / "decay.yaml").write_text(DECAY)
    (tmp_path / "task.stl").write_text(TASK)
    master, slave = os.openpty()
    # a pty reports no width: the line is cut to COLUMNS, which must hold the counts whatever the
    # environment of the test run says
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="200")
    proc = subprocess.Popen([sys.executable, "-m", "stlc", "simulate", "task.stl", "--delta", "0.5",
                             "--trials", "40000"], cwd=tmp_path, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    data = b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:          # the child closed the terminal
                break
            if not chunk:
                break
            data += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, data.decode(errors="replace")
    text = data.decode()
    assert "\r\x1b[Kstlc simulate: Monte Carlo: 40000 trials at δ = 0.5 … " in text
    assert re.search(r"\d+/40000 trials \(\d+ %\)", text)
    screen = [l.rstrip("\r") for l in _screen(text.replace("\r\n", "\n"))]
    assert any(re.fullmatch(r"stlc simulate: Monte Carlo: 40000 trials at δ = 0\.5 — [0-9.]+ s; 40000/40000 trials", l)
               for l in screen), screen
    assert b"40000 trials" in out                 # the result on stdout is untouched
