"""The pytest plugin: `*.stl` files with a `require` line become test items under --stlc."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SPEC = "model double_integrator\npredicate stay = 1 - p^2 >= 0\ninitial p in [-0.2, 0.2]\n" \
       "initial v in [-0.2, 0.2]\n{req}spec = G[0,3] stay\n"


def _registered() -> bool:
    """Is the plugin installed through its pytest11 entry point (a pip-installed stlc)?"""
    from importlib.metadata import entry_points

    return any(ep.name == "stlc" for ep in entry_points(group="pytest11"))


def _run(tmp_path, *args):
    if not _registered():  # a source checkout: load the plugin by name instead
        args = ("-p", "stlc.pytest_plugin", *args)
    (tmp_path / "pytest.ini").write_text("[pytest]\nstlc_trials = 50\nstlc_falsify_budget = 2\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
                          capture_output=True, text=True, cwd=tmp_path, env=env)


@pytest.mark.slow
def test_plugin_collects_specs_with_require_only_when_asked(tmp_path):
    (tmp_path / "good.stl").write_text(SPEC.format(req="require delta >= 0.05\n"))
    (tmp_path / "bad.stl").write_text(SPEC.format(req="require delta >= 5\n"))
    (tmp_path / "norequire.stl").write_text(SPEC.format(req=""))
    r = _run(tmp_path)
    assert r.returncode == 5, r.stdout + r.stderr            # nothing collected without --stlc
    r = _run(tmp_path, "--stlc")
    out = r.stdout + r.stderr
    assert r.returncode == 1, out
    assert "1 failed, 1 passed" in out, out
    assert "below the requirement" in out                       # the failure shows the summary
    assert "bad.stl: BELOW REQUIREMENT (certified " in out       # and says what failed, not "CERTIFIED"
    assert "norequire" not in out
