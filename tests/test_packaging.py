"""Build a wheel, install it into a fresh venv, and run the CLI from outside the checkout.

A data file that is not packaged (grammar, models, templates, examples) fails here, not for a user.

The venv is isolated from the *base* interpreter (``system_site_packages=False``: when pytest runs
inside a venv, a venv with system site packages would see the base interpreter's packages, not
those of the venv running the tests, and pass or fail by what the base happens to hold).  The
third-party dependencies come from the interpreter running the tests, through a ``.pth`` file
naming its site-packages (so the test needs no network); stlc itself comes only from the wheel,
installed first on the path, and the checkout is not on sys.path.  A test asserts where ``lark``
and ``numpy`` resolve from inside the venv.
"""

from __future__ import annotations

import os
import shutil
import site
import sysconfig
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# slow: building the wheel alone takes ~6 s and every test runs the installed CLI in a subprocess
pytestmark = [pytest.mark.packaging, pytest.mark.slow]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    # build from a copy, so the build never writes into the checkout
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv*", "__pycache__", ".hypothesis",
                                                           "build", "dist", "*.egg-info"))
    dist = work / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(dist), str(src)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    (wheel,) = dist.glob("stlc-*.whl")
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=False, system_site_packages=False, symlinks=os.name != "nt").create(env_dir)
    py = env_dir / ("Scripts" if os.name == "nt" else "bin") / "python"
    inner_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                     capture_output=True, text=True, check=True).stdout.strip())
    # the outer pip installs into the inner interpreter (which has no pip of its own); before the
    # .pth below exists, so an stlc installed in the outer environment (CI installs one, not
    # editable) cannot make pip call the wheel "already satisfied" and skip it
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--quiet",
                        "--ignore-installed", str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (py.parent / ("stlc.exe" if os.name == "nt" else "stlc")).exists(), "the wheel's console script"
    # the dependencies: the site-packages of the interpreter running the tests (a venv in CI)
    (inner_site / "_stlc_test_deps.pth").write_text("\n".join(outer_site_dirs()) + "\n")
    run_dir = work / "elsewhere"
    run_dir.mkdir()
    return {"wheel": wheel, "python": py, "bin": py.parent, "cwd": run_dir, "site": inner_site}


def outer_site_dirs() -> list[str]:
    """The site-packages of the interpreter running the tests (purelib, platlib)."""
    paths = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    return sorted(p for p in paths if p and Path(p).is_dir())


def test_dependencies_never_come_from_the_base_interpreter(installed):
    """lark and numpy resolve from the test interpreter's site-packages or the venv's, never from
    the base interpreter's site-packages (unless the tests themselves run on the base)."""
    code = "import lark, numpy, stlc; print(lark.__file__); print(numpy.__file__); print(stlc.__file__)"
    out = subprocess.run([str(installed["python"]), "-I", "-c", code], capture_output=True, text=True,
                         cwd=installed["cwd"])
    assert out.returncode == 0, out.stderr
    lark_file, numpy_file, stlc_file = out.stdout.split()
    allowed = [Path(p).resolve() for p in outer_site_dirs()] + [installed["site"].resolve()]
    for f in (lark_file, numpy_file):
        assert any(Path(f).resolve().is_relative_to(a) for a in allowed), (f, allowed)
    if sys.prefix != sys.base_prefix:
        base = {Path(p).resolve() for p in site.getsitepackages([sys.base_prefix])}
        for f in (lark_file, numpy_file):
            assert not any(Path(f).resolve().is_relative_to(b) for b in base), f
    assert Path(stlc_file).resolve().is_relative_to(installed["site"].resolve())


def test_missing_dependency_is_an_install_error_not_a_bug(installed, tmp_path):
    """Without lark on the path the CLI says which dependency is missing and exits 2."""
    shadow = tmp_path / "shadow"
    (shadow / "lark").mkdir(parents=True)
    (shadow / "lark" / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'lark'\", "
                                                 "name='lark')\n")
    example = installed["cwd"] / "segway_dep.stl"
    shutil.copy(ROOT / "examples" / "segway.stl", example)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(shadow)
    r = subprocess.run([str(installed["bin"] / "stlc"), "parse", str(example)], capture_output=True, text=True,
                       cwd=installed["cwd"], env=env)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "missing dependency 'lark'" in r.stderr and "pip install" in r.stderr
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr


def _run(inst, *args):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    return subprocess.run([str(inst["bin"] / "stlc"), *args], capture_output=True, text=True,
                          cwd=inst["cwd"], env=env)


def test_wheel_contains_data(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    for needed in ["stlc/_data/grammar/stl.lark", "stlc/_data/examples/segway.stl", "stlc/py.typed"]:
        assert needed in names, f"{needed} missing from the wheel"
    assert any(n.startswith("stlc/_data/models/") and n.endswith(".yaml") for n in names)
    meta = [n for n in names if n.endswith("METADATA")][0]
    text = zipfile.ZipFile(installed["wheel"]).read(meta).decode()
    for dep in ["lark", "numpy", "scipy", "sympy", "jinja2", "matplotlib", "pyyaml"]:
        assert f"Requires-Dist: {dep}" in text, f"{dep} not declared"


def test_installed_package_reads_packaged_data(installed):
    code = ("import stlc, stlc._resources as r; print(stlc.__file__); print(r.origin())")
    out = subprocess.run([str(installed["python"]), "-c", code], capture_output=True, text=True,
                         cwd=installed["cwd"])
    assert out.returncode == 0, out.stderr
    path, origin = out.stdout.split()
    assert str(installed["bin"].parent) in path, path
    assert origin == "package"


def test_installed_cli_parses_packaged_example(installed):
    example = installed["cwd"] / "segway.stl"
    shutil.copy(ROOT / "examples" / "segway.stl", example)
    r = _run(installed, "parse", str(example))
    assert r.returncode == 0, r.stderr
    assert "F[0, 2] mu1" in r.stdout and "delta0" in r.stdout and "delta1" in r.stdout


def test_installed_cli_reports_input_errors(installed):
    bad = installed["cwd"] / "bad.stl"
    bad.write_text("spec = G[0,1] (x >= \n")
    r = _run(installed, "parse", str(bad))
    assert r.returncode == 2
    assert f"{bad}:1:" in r.stderr and "Traceback" not in r.stderr


def test_installed_cli_monitors_packaged_trace(installed):
    code = ("import stlc._resources as r; d = r.data_dir('examples'); "
            "print(d.joinpath('segway.stl')); print(d.joinpath('traces').joinpath('segway_nominal.csv'))")
    out = subprocess.run([str(installed["python"]), "-c", code], capture_output=True, text=True,
                         cwd=installed["cwd"])
    assert out.returncode == 0, out.stderr
    spec, trace = out.stdout.split()
    assert "_data" in spec  # read from the installed package, not the checkout
    r = _run(installed, "monitor", spec, trace)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "satisfied" in r.stdout


def test_installed_models_listing(installed):
    r = _run(installed, "models")
    assert r.returncode == 0, r.stderr
    for name in ["segway", "single_integrator", "double_integrator", "inverted_pendulum", "segway_molnar"]:
        assert name in r.stdout
    r = _run(installed, "models", "show", "segway")
    assert r.returncode == 0, r.stderr
    assert "-13.8" in r.stdout  # the LQR gain


def test_installed_cli_checks_packaged_example_with_report(installed):
    example = installed["cwd"] / "double_integrator.stl"
    shutil.copy(ROOT / "examples" / "double_integrator.stl", example)
    html, cj = installed["cwd"] / "r.html", installed["cwd"] / "c.json"
    r = _run(installed, "check", str(example), "--trials", "20", "--falsify-budget", "1",
             "--report", str(html), "--json", str(cj))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "CERTIFIED" in r.stdout
    page = html.read_text()
    assert "<svg" in page and "stlc.certificate/2" in page  # templates and figures were found
    import json
    assert json.loads(cj.read_text())["verdict"] == "certified"
