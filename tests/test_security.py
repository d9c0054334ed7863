"""Regressions of the security review (issue "Security and robustness"), one test per defect.

D1: user text must never run as code.  The kernel module is generated and ``exec``-ed; before the
fix its docstring held the model's ``name:``, the ``--model`` path and the spec's file name as
they were, so a ``\"\"\"`` closed the docstring and what followed ran.  Every vector below is
run through ``check``, ``certify``, ``compile`` and worker processes, and must create no file.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlc.cli import main
from stlc.symbolic import compile_kernels

MARK = "PWNED"
# the payload closes a docstring, a string of either quote and a comment, then creates MARK
PAYLOAD = f'x"""+str(__import__("os").system("touch {MARK}"))+"""\'\'\'+open("{MARK}","w").close()#'

MODEL_TMPL = """\
name: {name}
description: {name}
source: {name}
states:
  - {{name: x, min: -2, max: 2}}
dynamics:
  x: -x
"""


def _yaml_str(s: str) -> str:
    """A double-quoted YAML scalar holding ``s`` exactly."""
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


@pytest.fixture
def hostile(tmp_path, monkeypatch):
    """A folder holding a hostile model file and spec files with hostile names; cwd is there."""
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "m.yaml"
    model.write_text(MODEL_TMPL.format(name=_yaml_str(PAYLOAD)))
    body = "predicate p = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nspec = G[0,1] p\n"
    specs = [tmp_path / "plain.stl"]
    specs[0].write_text(body)
    try:
        evil = tmp_path / (PAYLOAD.replace("/", "_") + ".stl")
        evil.write_text(body)
        specs.append(evil)
    except OSError:  # a file system that refuses the name has nothing to attack
        pass
    return tmp_path, model, specs


def _no_mark(folder: Path) -> None:
    assert not (folder / MARK).exists(), "user text was executed"
    assert not list(folder.rglob(MARK))


def test_D1_kernel_source_holds_no_user_text(hostile):
    from stlc.model import load_model
    from stlc.spec import parse_spec

    folder, model_path, specs = hostile
    m = load_model(str(model_path))
    assert m.name == PAYLOAD
    for spec in specs:
        k = compile_kernels(m, parse_spec(spec, m.signature()))
        assert PAYLOAD not in k.source and '"""+' not in k.source
        assert spec.name not in k.source and str(model_path) not in k.source
        # the only user names in the source are identifiers and repr() of plain strings
        for line in k.source.splitlines():
            assert MARK not in line
    _no_mark(folder)


@pytest.mark.parametrize("command", [pytest.param("check", marks=pytest.mark.slow), "certify", "compile", "simulate",
                                     "falsify", "parse"])
def test_D1_no_code_runs_from_names(hostile, command, capsys):
    folder, model_path, specs = hostile
    for spec in specs:
        args = [command, str(spec), "--model", str(model_path)]
        if command == "check":
            args += ["--trials", "16", "--falsify-budget", "1", "--json", str(folder / "c.json")]
        elif command == "certify":
            args += ["--json", str(folder / "c.json")]
        elif command == "compile":
            args += ["-o", str(folder / "k.py")]
        elif command == "simulate":
            args += ["--delta", "0.1", "--trials", "16"]
        elif command == "falsify":
            args += ["--falsify-budget", "1"]
        rc = main(args)
        capsys.readouterr()
        assert rc in (0, 1), f"{command} {spec.name}: exit {rc}"
        _no_mark(folder)
    if command == "compile":
        text = (folder / "k.py").read_text()
        assert PAYLOAD not in text


@pytest.mark.slow  # certifies on worker processes (~1.5 s idle)
def test_D1_no_code_runs_in_workers(hostile, capsys):
    folder, model_path, specs = hostile
    for spec in specs:
        rc = main(["simulate", str(spec), "--model", str(model_path), "--delta", "0.1", "--trials", "64",
                   "--workers", "2"])
        capsys.readouterr()
        assert rc in (0, 1)
        _no_mark(folder)


def test_D1_model_line_resolving_to_a_local_file(hostile, capsys):
    """``pytest --stlc`` on a repository: a spec's ``model`` line may name a file in the folder."""
    folder, model_path, _ = hostile
    spec = folder / "local.stl"
    spec.write_text(f"model ./{model_path.name}\npredicate p = 1 - x >= 0\nspec = G[0,1] p\n")
    rc = main(["check", str(spec), "--trials", "8", "--no-falsify"])
    capsys.readouterr()
    assert rc in (0, 1)
    _no_mark(folder)


@settings(max_examples=60, deadline=None)
@given(name=st.text(st.characters(blacklist_categories=("Cc", "Cs")), min_size=1, max_size=40)
       .filter(lambda t: t.strip() and "\ufeff" not in t))
def test_D1_no_model_name_reaches_the_source(name):
    """Whatever the model is called, the generated module is the same text."""
    from stlc.model import model_from_text

    m = model_from_text(MODEL_TMPL.format(name=_yaml_str(name)))
    ref = model_from_text(MODEL_TMPL.format(name="reference"))
    assert compile_kernels(m, None).source == compile_kernels(ref, None).source


def test_D1_unicode_state_names_cannot_collide():
    """Python NFKC-normalises identifiers: the ligature 'ﬁ' and 'fi' would be one variable."""
    import numpy as np

    from stlc.model.registry import python_model

    class M:
        states = ["ﬁ", "fi"]
        bounds = [(-1, 1), (-1, 1)]

        @staticmethod
        def f_cl(X):
            return np.stack([-X[:, 0], -2 * X[:, 1]], axis=1)

    m = python_model(M(), origin="test")
    from stlc.spec import Signature, parse_spec

    spec = parse_spec("spec = G[0,1] (1 - fi >= 0)", Signature({"fi": "state", "ﬁ": "state"}))
    k = compile_kernels(m, spec)
    X = np.array([[0.5, -0.25]])
    # h = 1 - fi reads the second column, not the first
    np.testing.assert_allclose(k.predicates[0].h(X), [1.25])
    assert os.path.basename(k.filename).startswith("<stlc-kernels ")


# --------------------------------------------------------------------------- D2, D15: YAML

BOMB = """\
a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
name: bomb
states: [{name: x, min: -1, max: 1}]
dynamics: {x: -x}
"""


def _model_error(text: str):
    from stlc.errors import ModelError
    from stlc.model import model_from_text

    with pytest.raises(ModelError) as info:
        model_from_text(text, source="m.yaml")
    return info.value


def test_D2_alias_bomb_is_refused_before_expansion():
    import resource
    import time

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    err = _model_error(BOMB)
    assert time.perf_counter() - t0 < 5.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000   # KiB
    assert "expands to more than" in err.message
    assert err.span is not None and err.span.line >= 1
    assert "m.yaml:" in err.render()


def test_D2_many_aliases_and_recursive_aliases_are_refused():
    many = "x: &x 1\nl: [" + ", ".join(["*x"] * 200) + "]\nname: m\nstates: [{name: x, min: -1, max: 1}]\n"
    assert "aliases" in _model_error(many).message
    assert "recursive alias" in _model_error("a: &a [*a]\n").message


def test_D2_a_few_aliases_still_work():
    from stlc.model import model_from_text

    m = model_from_text("name: m\nstates:\n  - &s {name: x, min: -1, max: 1}\n  - {<<: *s, name: y}\n"
                        "dynamics: {x: -x, y: -y}\n")
    assert [(s.name, s.lo, s.hi) for s in m.states] == [("x", -1.0, 1.0), ("y", -1.0, 1.0)]


def test_D15_duplicate_keys_are_an_error_naming_both_lines():
    text = ("name: m\nstates:\n  - {name: p, min: -1, max: 1}\n  - {name: v, min: -1, max: 1}\n"
            "dynamics: {p: v, v: -p, p: -p}\n")
    err = _model_error(text)
    assert "duplicate key 'p'" in err.message and "first at line 5" in err.message
    assert err.span.line == 5
    err = _model_error("name: a\nname: b\nstates: []\n")
    assert "duplicate key 'name'" in err.message and err.span.line == 2


@pytest.mark.parametrize("text,what", [
    ("name: m\nx: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than"),
    ("name: m\nstates: [{name: x, min: " + "9" * 5000 + ", max: 1}]\n", "too long"),
    ("name: m\nstates: [{name: x, min: -1, max: 1}]\ndynamics: {x: " + "1" * 200 + "}\n", "too long"),
])
def test_D9_hostile_yaml_is_an_input_error(text, what):
    assert what in _model_error(text).message


def test_D9_a_device_or_huge_file_is_not_read(tmp_path):
    from stlc.errors import ModelError
    from stlc.model.schema import load_yaml_model

    with pytest.raises(ModelError, match="not a regular file"):
        load_yaml_model("/dev/zero")
    big = tmp_path / "big.yaml"
    with open(big, "wb") as fh:
        fh.truncate(2 << 20)
    with pytest.raises(ModelError, match="at most"):
        load_yaml_model(big)


# --------------------------------------------------------------------------- D7, D9: specs

def test_D7_chained_lets_are_refused_quickly_with_a_location():
    import time

    from stlc.errors import SpecError
    from stlc.spec import Signature, parse_spec

    lines = ["let a0 = x"] + [f"let a{k} = a{k - 1} * a{k - 1}" for k in range(1, 26)]
    text = "\n".join(lines) + "\npredicate p = a25 >= 0\nspec = G[0,1] p\n"
    assert len(text) < 700
    t0 = time.perf_counter()
    with pytest.raises(SpecError) as info:
        parse_spec(text, Signature({"x": "state"}), source="bomb.stl")
    assert time.perf_counter() - t0 < 2.0
    err = info.value
    assert "nodes once its `let`s are inlined" in err.message
    assert err.span is not None and err.span.line <= 26
    assert err.render().startswith("bomb.stl:")


def test_D7_shared_lets_within_the_bound_still_work():
    from stlc.spec import Signature, parse_spec

    lines = ["let a0 = x"] + [f"let a{k} = a{k - 1} * a{k - 1}" for k in range(1, 8)]
    spec = parse_spec("\n".join(lines) + "\npredicate p = a7 >= 0\nspec = G[0,1] p\n",
                      Signature({"x": "state"}))
    # the IR is a DAG: the two operands of every product are one object
    e = spec.predicate("p").expr
    assert e.left is e.right


@pytest.mark.slow  # times parses of 2,000 and 8,000 conjuncts (~1 s idle)
def test_D7_long_conjunction_chains_are_linear():
    import time

    from stlc.spec import Signature, ir, parse_spec

    def parse(n):
        text = "predicate p = x >= 0\nspec = " + " & ".join(f"F[0,{i + 1}] p" for i in range(n)) + "\n"
        t0 = time.perf_counter()
        spec = parse_spec(text, Signature({"x": "state"}))
        return time.perf_counter() - t0, spec

    t1, s1 = parse(2000)
    t2, s2 = parse(8000)
    assert len(s2.formula.args) == 8000
    # a repeated conjunct is kept once (a ∧ a = a)
    from stlc.spec import Signature as S
    assert isinstance(parse_spec("predicate p = x >= 0\nspec = " + " & ".join(["F[0,1] p"] * 50) + "\n",
                                 S({"x": "state"})).formula, ir.Eventually)
    assert t2 < 8 * t1 + 1.0   # 4× the operands: linear is 4×, quadratic would be 16×


@pytest.mark.parametrize("expr,why", [
    ("1/0 - x", "division by zero"),
    ("1e308*10 - x", "overflows"),
    ("10^400 - x", "overflows"),
    ("sqrt(-1) - x", "outside the domain"),
    ("log(0) + x", "outside the domain"),
    ("(-8)^(1/3) + x", "complex"),
    ("exp(1000) - x", "overflows"),
])
def test_D9_non_finite_constants_are_input_errors_with_a_location(expr, why):
    from stlc.errors import SpecError
    from stlc.spec import Signature, parse_spec

    with pytest.raises(SpecError) as info:
        parse_spec(f"predicate p = {expr} >= 0\nspec = G[0,1] p\n", Signature({"x": "state"}),
                   source="c.stl")
    err = info.value
    assert "not a finite real number" in err.message and why in err.message, err.message
    assert err.span.line == 1 and err.span.column >= 15
    assert "^" in err.render()


def test_D9_huge_and_device_spec_files_are_refused(tmp_path):
    from stlc.errors import SpecError
    from stlc.spec import parse_spec

    with pytest.raises(SpecError, match="not a regular file"):
        parse_spec(Path("/dev/zero"))
    big = tmp_path / "big.stl"
    with open(big, "wb") as fh:
        fh.truncate(3 << 20)
    with pytest.raises(SpecError, match="at most"):
        parse_spec(big)


# --------------------------------------------------------------------------- D8, D13

def _run(tmp_path, text, *extra, model="segway"):
    spec = tmp_path / "t.stl"
    spec.write_text(f"model {model}\n{text}")
    return main(["check", str(spec), "--trials", "8", "--no-falsify", "--json", str(tmp_path / "c.json"),
                 *extra])


@pytest.mark.slow
def test_D8_atan2_with_a_constant_is_not_an_internal_error(tmp_path, capsys):
    rc = _run(tmp_path, "predicate p = atan2(theta, 2) + 0.5 >= 0\nspec = G[0,1] p\n")
    err = capsys.readouterr().err
    assert rc in (0, 1), err
    assert "internal error" not in err


def test_D8_sympy_atan_maps_back_to_the_ir():
    import sympy

    from stlc.spec import ir
    from stlc.symbolic.expr import from_sympy

    x = sympy.Symbol("x", real=True)
    e = from_sympy(sympy.atan(x / 2))
    assert isinstance(e, ir.Call) and e.fn == "atan2" and e.args[1] == ir.Num(1.0)


def test_D13_complex_predicates_are_input_errors(tmp_path, capsys):
    rc = _run(tmp_path, "predicate p = sqrt(-theta^2 - 1) >= 0\nspec = G[0,1] p\n")
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "t.stl:2:1: error: predicate 'p' is not a real-valued function" in err


def test_D13_monitor_never_calls_a_non_finite_value_satisfied(tmp_path, capsys):
    spec = tmp_path / "n.stl"
    trace = tmp_path / "n.csv"
    trace.write_text("time,theta\n0,0.1\n0.5,0.2\n1,0.3\n")
    for text in ("spec = G[0,1] (1/(theta - theta) >= 0)\n", "spec = G[0,1] (0/(theta - theta) >= 0)\n",
                 "spec = F[0,1] (theta - 1 >= 0) | (log(theta - 1) >= 0)\n"):
        spec.write_text(text)
        rc = main(["monitor", str(spec), str(trace)])
        err = capsys.readouterr().err
        assert rc == 2, (text, err)
        assert f"{spec}:1:" in err and ("infinite" in err or "NaN" in err)


# --------------------------------------------------------------------------- D9, D14: user code

FLAKY_MODEL = '''
import numpy as np

CALLS = {"n": 0}


class Flaky:
    states = ["x"]
    bounds = [(-2, 2)]

    @staticmethod
    def f_cl(X):
        CALLS["n"] += 1
        if CALLS["n"] > 3:          # passes the load-time probe, fails in the stages
            raise RuntimeError("solver diverged")
        return -X


class Exits:
    states = ["x"]
    bounds = [(-2, 2)]

    @staticmethod
    def f_cl(X):
        CALLS["n"] += 1
        if CALLS["n"] > 3:
            raise SystemExit(0)
        return -X


class Fine:
    states = ["x"]
    bounds = [(-2, 2)]

    @staticmethod
    def f_cl(X):
        return -X
'''


@pytest.fixture
def pymodels(tmp_path):
    path = tmp_path / "user_models.py"
    path.write_text(FLAKY_MODEL)
    spec = tmp_path / "t.stl"
    spec.write_text("predicate p = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nspec = G[0,1] p\n")
    return path, spec


@pytest.mark.parametrize("name", ["Flaky", "Exits"])
def test_D9_D14_failing_python_models_are_input_errors(pymodels, name, capsys):
    path, spec = pymodels
    rc = main(["simulate", str(spec), "--model", f"{path}:{name}", "--delta", "0.1", "--trials", "8"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "the Python model raised" in err and ("RuntimeError" in err or "SystemExit" in err)
    assert "internal error" not in err


def test_D14_systemexit_never_means_success(pymodels, capsys):
    path, spec = pymodels
    rc = main(["check", str(spec), "--model", f"{path}:Exits", "--trials", "8", "--no-falsify"])
    capsys.readouterr()
    assert rc == 2


def test_D9_python_models_run_in_workers(pymodels, capsys):
    path, spec = pymodels
    rc = main(["simulate", str(spec), "--model", f"{path}:Fine", "--delta", "0.1", "--trials", "64",
               "--workers", "2", "--json", "-"])
    out = capsys.readouterr().out
    assert rc == 0, out
    import json

    assert json.loads(out)["validation"]["satisfied"] == 64


def test_D9_a_predicate_undefined_in_the_domain_is_an_input_error(tmp_path, capsys):
    rc = _run(tmp_path, "predicate p = log(theta + 0.3) >= 0\nspec = G[0,1] p\n")
    err = capsys.readouterr().err
    assert rc == 2
    assert "t.stl:2:1: error: predicate 'p' is undefined (NaN) at (x = " in err
    assert "theta = -0.4" in err and "domain" in err


# --------------------------------------------------------------------------- D3, D4, D5: outputs

DECAY = "name: decay\nstates:\n  - {name: x, min: -2, max: 2}\ndynamics:\n  x: -x\n"
TASK = "predicate p = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nspec = G[0,1] p\n"
QUICK = ["--trials", "8", "--no-falsify"]


@pytest.fixture
def decay(tmp_path):
    model = tmp_path / "m.yaml"
    model.write_text(DECAY)
    spec = tmp_path / "t.stl"
    spec.write_text(TASK)
    return model, spec


@pytest.mark.parametrize("opt", ["--json", "--report", "--junit"])
def test_D3_an_output_may_not_be_the_model_file(decay, opt, capsys):
    model, spec = decay
    before = model.read_bytes()
    rc = main(["check", str(spec), "--model", str(model), opt, str(model), *QUICK])
    err = capsys.readouterr().err
    assert rc == 2 and "refusing to overwrite the input file" in err
    assert model.read_bytes() == before


def test_D3_an_output_may_not_be_the_model_named_by_the_spec(decay, capsys):
    model, spec = decay
    spec.write_text(f"model ./{model.name}\n" + TASK)
    before = model.read_bytes()
    rc = main(["certify", str(spec), "--json", str(model)])
    assert rc == 2 and "refusing to overwrite" in capsys.readouterr().err
    assert model.read_bytes() == before


def test_D3_the_same_file_through_a_symlink_or_two_options(decay, capsys):
    model, spec = decay
    link = spec.parent / "link.stl"
    link.symlink_to(spec)
    assert main(["check", str(spec), "--model", str(model), "--json", str(link), *QUICK]) == 2
    out = spec.parent / "same.json"
    assert main(["check", str(spec), "--model", str(model), "--json", str(out), "--junit", str(out), *QUICK]) == 2
    capsys.readouterr()
    assert spec.read_text() == TASK and not out.exists()


@pytest.mark.slow  # a whole check per device written (~1 s idle)
def test_D4_devices_and_fifos_are_written_directly(decay, capsys):
    import stat
    import threading

    model, spec = decay
    assert main(["check", str(spec), "--model", str(model), "--json", "/dev/null", *QUICK]) == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    fifo = spec.parent / "pipe"
    os.mkfifo(fifo)
    got = {}

    def read():
        with open(fifo, "rb") as fh:
            got["data"] = fh.read()

    t = threading.Thread(target=read)
    t.start()
    assert main(["check", str(spec), "--model", str(model), "--json", str(fifo), *QUICK]) == 0
    t.join(30)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    import json

    assert json.loads(got["data"])["schema"] == "stlc.certificate/2"
    capsys.readouterr()
    assert main(["check", str(spec), "--model", str(model), "--json", "-", *QUICK]) == 0
    assert json.loads(capsys.readouterr().out)["schema"] == "stlc.certificate/2"


def test_D5_outputs_are_checked_before_the_work_and_written_all_or_none(decay, monkeypatch, capsys):
    import stlc.pipeline as P

    model, spec = decay
    old = spec.parent / "c.json"
    old.write_text("old")
    ran = []
    monkeypatch.setattr(P, "_run_check", lambda *a, **k: ran.append(1))
    rc = main(["check", str(spec), "--model", str(model), "--json", str(old),
               "--report", str(spec.parent / "missing" / "r.html"), *QUICK])
    assert rc == 2 and not ran and old.read_text() == "old"
    assert "does not exist" in capsys.readouterr().err
    monkeypatch.undo()

    import stlc.report.html as H

    def broken(*a, **k):
        raise RuntimeError("renderer failed")

    monkeypatch.setattr(H, "html_text", broken)
    rc = main(["check", str(spec), "--model", str(model), "--json", str(old),
               "--report", str(spec.parent / "r.html"), *QUICK])
    capsys.readouterr()
    assert rc == 3 and old.read_text() == "old" and not (spec.parent / "r.html").exists()
    assert [p.name for p in spec.parent.iterdir() if p.name.startswith(".")] == []


def test_outputs_follow_the_umask_and_say_what_they_wrote(decay, capsys):
    model, spec = decay
    out = spec.parent / "c.json"
    old = os.umask(0o022)
    try:
        assert main(["check", str(spec), "--model", str(model), "--json", str(out), *QUICK]) == 0
    finally:
        os.umask(old)
    assert (os.stat(out).st_mode & 0o777) == 0o644
    assert f"wrote {out}" in capsys.readouterr().err
    os.chmod(out, 0o600)
    assert main(["check", str(spec), "--model", str(model), "--json", str(out), *QUICK]) == 0
    assert (os.stat(out).st_mode & 0o777) == 0o600      # a replaced file keeps its mode


def test_staged_outputs_are_invisible_until_moved(tmp_path):
    """A killed run leaves no stray file: on Linux the staged content has no name."""
    from stlc.io import _stage

    target = tmp_path / "out.json"
    st = _stage(target, "{}")
    try:
        if st.fd is not None:
            assert list(tmp_path.iterdir()) == []
        st.move_into_place(target)
    finally:
        st.discard()
    assert target.read_text() == "{}" and list(tmp_path.iterdir()) == [target]


@pytest.mark.parametrize("args", [["--dt", "nan"], ["--dt", "-1"], ["--dt", "0"], ["--trials", "1e12"],
                                  ["--trials", "1000000000000"], ["--require", "nan"], ["--delta", "inf"],
                                  ["--falsify-budget", "-5"], ["--workers", "0"], ["--seed", "-1"]])
def test_D9_bad_command_line_numbers_exit_2(decay, args, capsys):
    model, spec = decay
    assert main(["check", str(spec), "--model", str(model), *args]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err


# --------------------------------------------------------------------------- D6: traces

def _trace_error(path):
    from stlc.errors import TraceError
    from stlc.trace import load_trace

    with pytest.raises(TraceError) as info:
        load_trace(path)
    return info.value


def test_D6_npz_zip_bomb_is_refused_from_its_headers(tmp_path, monkeypatch):
    import numpy as np

    bomb = tmp_path / "bomb.npz"
    np.savez_compressed(bomb, time=np.arange(3.0), x=np.zeros(4_000_000))   # 32 MB, ~30 KB on disk
    assert bomb.stat().st_size < 200_000
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "16MiB")
    err = _trace_error(bomb)
    assert "memory budget" in err.message


def test_D6_npz_header_claiming_more_than_it_holds(tmp_path):
    import io
    import zipfile

    import numpy as np
    from numpy.lib import format as npformat

    path = tmp_path / "liar.npz"
    with zipfile.ZipFile(path, "w") as zf:
        buf = io.BytesIO()
        npformat.write_array(buf, np.arange(3.0))
        zf.writestr("time.npy", buf.getvalue())
        head = io.BytesIO()
        npformat.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
        zf.writestr("x.npy", head.getvalue() + b"\0" * 64)
    err = _trace_error(path)
    assert "claims 1,000,000,000,000 values" in err.message


def test_D6_npy_named_npz_and_huge_csv(tmp_path, monkeypatch):
    import numpy as np

    npy = tmp_path / "t.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.arange(3.0))
    assert "single .npy array" in _trace_error(npy).message
    csv = tmp_path / "sparse.csv"
    with open(csv, "wb") as fh:
        fh.write(b"time,x\n")
        fh.truncate(64 << 20)
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "256MiB")
    assert "memory budget" in _trace_error(csv).message
    assert "not a regular file" in _trace_error("/dev/zero").message


# --------------------------------------------------------------------------- D11: class-K alpha

@pytest.mark.parametrize("alpha,ok", [("10*h", True), ("h^3 + h", True), ("1000", False), ("-h", False),
                                      ("1", False), ("h - h^2", False), ("h^2", True), ("sin(h)", False)])
def test_D11_class_k_is_checked(alpha, ok):
    import numpy as np

    from stlc.certify import sound
    from stlc.spec import Signature, parse_spec

    spec = parse_spec(f"predicate p = 2 - x^2 >= 0\nalpha p = {alpha}\nspec = G[0,1] p\n",
                      Signature({"x": "state"}))
    a = spec.alpha_for("p")
    region = sound.Region(("x",), np.array([-2.0]), np.array([2.0]))
    got, why = sound.class_k_check(a, spec.predicate("p").expr, region)
    assert got == ok, why


def test_D11_a_constant_alpha_beside_an_automatic_one_is_violated(tmp_path):
    from stlc.certify.delta0 import _class_k_assumption, literal_barriers
    from stlc.spec import classify
    from stlc.task import load_task

    model = tmp_path / "m.yaml"
    model.write_text("name: d2\nstates:\n  - {name: x1, min: -2, max: 2}\n  - {name: x2, min: -2, max: 2}\n"
                     "dynamics:\n  x1: -x1\n  x2: -x2\n")
    spec = tmp_path / "t.stl"

    def status(alphas: str) -> tuple[str, str]:
        spec.write_text("predicate stay = 1 - x1^2 >= 0\npredicate keep = 1 - x2^2 >= 0\n" + alphas
                        + "spec = G[0,1] (stay & keep)\n")
        task = load_task(spec, str(model))
        (conj,) = classify(task.spec.formula)
        a = _class_k_assumption(literal_barriers(conj, task), task)
        return a.status, a.detail

    st, why = status("alpha stay = 1000\nalpha keep = auto\n")
    assert st == "violated" and "α(0) = 1000" in why          # was "verified" (any for all)
    st, why = status("alpha stay = -h\n")
    assert st == "violated" and "decreases" in why
    st, why = status("alpha stay = 5*h\nalpha keep = auto\n")
    assert st == "verified" and "stay" in why


# --------------------------------------------------------------------------- lower severity

def test_bom_accepted_and_non_ascii_digits_refused_in_every_format(tmp_path):
    from stlc.errors import ModelError, SpecError, TraceError
    from stlc.model import model_from_text
    from stlc.spec import Signature, parse_spec
    from stlc.trace import load_trace

    sig = Signature({"x": "state"})
    spec = tmp_path / "bom.stl"
    spec.write_bytes("\ufeffpredicate p = 1 - x >= 0\nspec = G[0,1] p\n".encode())
    assert parse_spec(spec, sig).predicate("p") is not None
    csv = tmp_path / "bom.csv"
    csv.write_bytes("\ufefftime,x\n0,1\n1,2\n".encode())
    assert load_trace(csv).columns["x"].tolist() == [1.0, 2.0]
    assert model_from_text("\ufeffname: m\nstates: [{name: x, min: -1, max: 1}]\ndynamics: {x: -x}\n").name == "m"

    arabic = "\u0661"     # ARABIC-INDIC DIGIT ONE: float() would read it as 1
    with pytest.raises(SpecError):
        parse_spec(f"predicate p = {arabic} - x >= 0\nspec = G[0,1] p\n", sig)
    csv.write_text(f"time,x\n0,{arabic}\n1,2\n")
    with pytest.raises(TraceError, match="ASCII"):
        load_trace(csv)
    with pytest.raises(ModelError):
        model_from_text(f"name: m\nstates: [{{name: x, min: '-{arabic}', max: 1}}]\ndynamics: {{x: -x}}\n")


# ---------------------------------------------------------------- control characters (lower severity)

#: a double-quoted YAML scalar: ESC [31m, ESC ]0; (a title), BEL, RIGHT-TO-LEFT OVERRIDE
ESC_NAME_YAML = '"m\\e[31mRED\\e]0;title\\a\\u202e"'


def test_control_characters_never_reach_the_terminal_or_the_junit_xml(tmp_path, monkeypatch, capsys):
    """A model name and a spec file name holding ANSI escapes, a BEL and a bidi override: the
    summary, the diagnostics and the JUnit XML show them escaped; the XML parses."""
    import xml.etree.ElementTree as ET

    monkeypatch.chdir(tmp_path)
    model = tmp_path / "m.yaml"
    model.write_text(MODEL_TMPL.format(name=ESC_NAME_YAML))
    spec = tmp_path / "s\x1b[2Jx.stl"
    spec.write_text("predicate p = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nspec = G[0,1] p\n")
    rc = main(["check", str(spec), "--model", str(model), "--trials", "16", "--falsify-budget", "1",
               "--junit", str(tmp_path / "j.xml"), "--verbose"])
    out = capsys.readouterr()
    assert rc in (0, 1)
    for text in (out.out, out.err):
        assert "\x1b" not in text and "\x07" not in text and "\u202e" not in text
    xml = (tmp_path / "j.xml").read_text()
    ET.fromstring(xml)                      # raises on a control character
    assert "\x1b" not in xml
    # a diagnostic naming the file escapes it too
    bad = tmp_path / "b\x1b[2Jad.stl"
    bad.write_text("spec = G[0,1] (x >= )\n")
    rc = main(["parse", str(bad), "--model", str(model)])
    err = capsys.readouterr().err
    assert rc == 2 and "\x1b" not in err and "b\\x1b[2Jad.stl:1:" in err


def test_printable_keeps_text_and_escapes_controls():
    from stlc.errors import printable

    assert printable("δ ≥ 0.2\tok\n") == "δ ≥ 0.2\tok\n"
    assert printable("a\x00b\x1bc\x9bd\u2066") == "a\\x00b\\x1bc\\x9bd\\u2066"
