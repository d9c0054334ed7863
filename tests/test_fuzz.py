"""The fuzz harness: hostile specs, models, traces, certificates and command lines.

Every case runs the real CLI (``stlc.cli.main``) in a forked child of ``tests/fuzz_server.py``
under ``resource.setrlimit`` (address space 3 GiB, CPU time), with its own folder as cwd, and
must

* exit 0, 1 or 2, never 3 (a bug) and never by a signal, an escaped exception or the limits;
* print no traceback;
* create no file outside its folder (and no ``PWNED`` marker anywhere: the injection payloads
  try to create one).

Two parts: the corpus in ``tests/data/hostile/`` (one file per reproducer of the security
review and the usual hostile shapes), and random cases from Hypothesis, seeded by the commit
(``git rev-parse HEAD``; a fixed seed outside a checkout) so a CI run is reproducible and each
commit explores new cases.  The default run takes well under 60 s; ``pytest -m fuzz`` runs the
long version (``STLC_FUZZ_EXAMPLES``, default 2,000 cases).  The figures of a run (cases,
exits, peak memory, slowest case) are printed at the end of the module (``pytest -s``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zlib
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "data" / "hostile"
ROOT = HERE.parent
TIMEOUT = 30.0
MEMORY = 3 << 30
STATS: list[dict] = []


def _commit_seed() -> int:
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head = ""
    return zlib.crc32(head.encode()) if head else 20261215


class Server:
    def __init__(self) -> None:
        env = dict(os.environ)
        env.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                    "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]),
                    "MPLBACKEND": "svg"})
        self.proc = subprocess.Popen([sys.executable, str(HERE / "fuzz_server.py")], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
        ready = json.loads(self.proc.stdout.readline())
        assert ready == {"ready": True}

    def run(self, argv: list[str], cwd: Path, timeout: float = TIMEOUT) -> dict:
        self.proc.stdin.write(json.dumps({"argv": argv, "cwd": str(cwd), "timeout": timeout,
                                          "memory": MEMORY}) + "\n")
        self.proc.stdin.flush()
        res = json.loads(self.proc.stdout.readline())
        res["stderr"] = (cwd / "stderr.txt").read_text(errors="replace")
        res["stdout"] = (cwd / "stdout.txt").read_text(errors="replace")
        return res

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(10)


@pytest.fixture(scope="module")
def server():
    s = Server()
    yield s
    s.close()
    _report()


def _report() -> None:
    if not STATS:
        return
    exits = Counter("signal" if r["signal"] else "timeout" if r["timed_out"] else r["rc"] for r in STATS)
    peak = max(r["maxrss_kib"] for r in STATS)
    slow = max(STATS, key=lambda r: r["seconds"])
    print(f"\nfuzz: {len(STATS)} cases, exits {dict(sorted(exits.items(), key=str))}, "
          f"peak RSS {peak / 1024:.0f} MiB, slowest {slow['seconds']:.2f} s ({' '.join(slow['argv'][:2])})")


def _snapshot(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def _check(server: Server, argv: list[str], case: Path, *, base: Path, allowed=(0, 1, 2)) -> dict:
    outside = _snapshot(base)
    root_before = _snapshot(ROOT)
    res = server.run(argv, case)
    res["argv"] = argv
    STATS.append(res)
    what = f"{' '.join(argv)}\n--- stderr ---\n{res['stderr'][-3000:]}"
    assert not res["timed_out"], f"timed out after {TIMEOUT} s: {what}"
    assert res["signal"] is None, f"killed by signal {res['signal']} (limits?): {what}"
    assert res["rc"] in allowed, f"exit {res['rc']}: {what}"
    assert "Traceback" not in res["stderr"], what
    assert "internal error" not in res["stderr"], what
    assert _snapshot(base) - outside <= {case.name}, f"files created outside the case folder: {what}"
    assert _snapshot(ROOT) == root_before, f"files created in the checkout: {what}"
    assert not list(case.rglob("PWNED")) and not (ROOT / "PWNED").exists(), f"code was executed: {what}"
    return res


# --------------------------------------------------------------------------- the corpus

def _corpus_cases() -> list[tuple[str, list[str]]]:
    """(id, argv template) per corpus file; ``{f}`` is the file, ``{d}`` the case folder."""
    fast = ["--trials", "8", "--no-falsify", "--resolution", "7", "--cells", "2", "--time-budget", "60"]
    cases = []
    for f in sorted(CORPUS.iterdir()):
        if f.name in ("decay.yaml", "probe.stl", "probe_trace.stl"):
            continue
        if f.suffix == ".stl":
            cases.append((f.name + ":parse", ["parse", "{f}", "--model", "{d}/decay.yaml"]))
            cases.append((f.name + ":check", ["check", "{f}", "--model", "{d}/decay.yaml", *fast]))
        elif f.suffix == ".yaml":
            cases.append((f.name + ":certify", ["certify", "{d}/probe.stl", "--model", "{f}",
                                                "--resolution", "7", "--cells", "2"]))
            cases.append((f.name + ":models", ["models", "show", "{f}"]))
        elif f.suffix == ".csv":
            cases.append((f.name + ":monitor", ["monitor", "{d}/probe_trace.stl", "{f}"]))
        elif f.suffix == ".json":
            cases.append((f.name + ":report", ["report", "{f}", "--report", "{d}/out.html", "--junit",
                                               "{d}/out.xml"]))
    return cases


def _case_dir(tmp_path: Path) -> tuple[Path, Path]:
    base = tmp_path
    case = base / "case"
    shutil.copytree(CORPUS, case)
    return base, case


@pytest.mark.parametrize("name,template", _corpus_cases(), ids=[c[0] for c in _corpus_cases()])
def test_corpus(server, tmp_path, name, template):
    base, case = _case_dir(tmp_path)
    f = case / name.split(":")[0]
    argv = [a.replace("{f}", str(f)).replace("{d}", str(case)) for a in template]
    res = _check(server, argv, case, base=base)
    stem, command = name.split(":")
    # the reproducers of the review that are input errors (D13 is found when the kernels are
    # compiled, which `parse` does not do)
    must_fail = stem.startswith(("D2_", "D7_let", "D9_const", "D15_", "python_tag", "deep.",
                                 "long_int",
                                 "bigint", "recursive", "huge_number", "nul", "control", "unicode",
                                 "nan.", "ragged", "nonmonotone", "huge_numbers", "arabic", "wrong",
                                 "not_json")) or (stem.startswith(("D13_", "D9_huge")) and command != "parse")
    if must_fail:
        assert res["rc"] == 2, res["stderr"]
        assert "error:" in res["stderr"]


# --------------------------------------------------------------------------- random cases

HOSTILE_NUMBERS = ["nan", "inf", "-inf", "-1", "0", "1e308", "1e-320", "1e12", "1000000000000", "", "abc",
                   "-", "0x10", "1_000", "\u0661", "3.5", "2"]
HOSTILE_TEXT = ["1/0", "1e308*10", "10^400", "sqrt(-1)", "log(0)", "(" * 200, ")" * 5, "\x00", "\ufeff",
                "\x1b[31m", "\u03b8", '"""', "'''", "__import__('os')", "x.__class__", "G[0,1e308]",
                "F[-1,1]", "U[2,1]", "& & &", "!" * 300, "9" * 400, "let", "predicate", "spec =",
                "alpha p = 1000", "assume lipschitz 1e308", "require delta >= nan", "initial x in [1, -1]",
                "domain x in [-1e308, 1e308]", "norm()", "atan2(x)", "min()", "x^x^x^x", "# comment"]
SEED_SPEC = ("predicate p = 1 - x^2 >= 0\npredicate q = y + 1 >= 0\ninitial x in [-0.5, 0.5]\n"
             "initial y in [-0.5, 0.5]\nspec = G[0,1] p & F[0,1] q\n")
SEED_MODEL = "name: decay\nstates:\n  - {name: x, min: -2, max: 2}\n  - {name: y, min: -2, max: 2}\ndynamics:\n  x: -x\n  y: -2*y\n"
SEED_TRACE = "time,x,y\n0,0.1,0.2\n0.5,0.2,0.1\n1,0.3,0.0\n"
YAML_BITS = ["&a [1]", "*a", "!!python/object:os.system", "{x: 1, x: 2}", ".nan", "- - - -", "[" * 80,
             "9" * 300, "'\\x00'", "!!binary aGVsbG8=", "? [a]", ": :", "\t", "name: other"]


def _mutate(text: str, draws: list[tuple[int, int, str]]) -> str:
    for pos, cut, ins in draws:
        p = pos % (len(text) + 1)
        text = text[:p] + ins + text[p + cut % 4:]
    return text


mutations = st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 3), st.sampled_from(HOSTILE_TEXT)),
                     min_size=1, max_size=4)
yaml_mutations = st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 3), st.sampled_from(YAML_BITS)),
                          min_size=1, max_size=3)
csv_mutations = st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 3),
                                   st.sampled_from(["nan", "inf", ",", "\n", "1e400", "\u0661", "-", "time", "\x00",
                                                    ";", '"', "\ufeff", "0", "-1"])), min_size=1, max_size=3)

case_kinds = st.one_of(
    st.tuples(st.just("spec"), mutations),
    st.tuples(st.just("model"), yaml_mutations),
    st.tuples(st.just("trace"), csv_mutations),
    st.tuples(st.just("options"), st.lists(st.tuples(
        # not --time-budget: a huge budget is a licence for long work, which the case's timeout would call a hang
        st.sampled_from(["--dt", "--trials", "--delta", "--require", "--seed", "--resolution", "--cells",
                         "--falsify-budget", "--falsify-evaluations", "--workers"]),
        st.sampled_from(HOSTILE_NUMBERS)), min_size=1, max_size=3)),
)

N_EXAMPLES = int(os.environ.get("STLC_FUZZ_EXAMPLES", "2000"))


def _random_case(server, tmp_path_factory, kind, draws):
    base = tmp_path_factory.mktemp("fuzz")
    case = base / "case"
    case.mkdir()
    (case / "m.yaml").write_text(SEED_MODEL)
    (case / "t.stl").write_text(SEED_SPEC)
    fast = ["--trials", "8", "--no-falsify", "--resolution", "7", "--cells", "2", "--time-budget", "60"]
    if kind == "spec":
        (case / "t.stl").write_text(_mutate(SEED_SPEC, draws), encoding="utf-8", errors="surrogatepass")
        argv = ["check", str(case / "t.stl"), "--model", str(case / "m.yaml"), *fast]
    elif kind == "model":
        (case / "m.yaml").write_text(_mutate(SEED_MODEL, draws))
        argv = ["certify", str(case / "t.stl"), "--model", str(case / "m.yaml"), "--resolution", "7",
                "--cells", "2"]
    elif kind == "trace":
        (case / "tr.csv").write_text(_mutate(SEED_TRACE, draws))
        (case / "t.stl").write_text("spec = G[0,1] (1 - abs(x) >= 0) & F[0,1] (y >= 0)\n")
        argv = ["monitor", str(case / "t.stl"), str(case / "tr.csv")]
    else:
        opts = [a for pair in draws for a in pair]
        # the work a hostile option asks for is refused by the budgets, not done: 20 s at most
        argv = ["check", str(case / "t.stl"), "--model", str(case / "m.yaml"), "--trials", "8", "--no-falsify",
                "--resolution", "7", "--cells", "2", "--time-budget", "20", *opts]
    _check(server, argv, case, base=base)


@seed(_commit_seed())
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(case_kinds)
def test_random_cases(server, tmp_path_factory, case):
    _random_case(server, tmp_path_factory, *case)


@pytest.mark.fuzz
@pytest.mark.slow
@seed(_commit_seed())
@settings(max_examples=N_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(case_kinds)
def test_random_cases_long(server, tmp_path_factory, case):
    _random_case(server, tmp_path_factory, *case)
