"""A pytest plugin: ``*.stl`` files with a ``require delta >= X`` line become test items.

Opt in with ``pytest --stlc`` (or ``stlc = true`` under ``[tool.pytest.ini_options]``).  Each
collected spec runs :func:`stlc.check` with its ``model`` line (a built-in or entry-point name,
or a YAML path relative to the spec file, e.g. ``model ./pendulum.yaml``; never a Python file)
and passes when the certificate is certified and meets the requirement; a failure names what
failed (``BELOW REQUIREMENT (certified 0.2045 < 0.5)``, ``NOT CERTIFIED``, ``UNSOUND``) and
shows the certificate summary.  The options
``stlc_trials``, ``stlc_falsify_evaluations`` and ``stlc_falsify_budget`` (ini) trade
thoroughness for speed; the falsifier's evaluation budget makes the result the same on any
machine, its time cap (``stlc_falsify_budget``, seconds, empty for the default) only stops it early.
"""

from __future__ import annotations

import re

import pytest

_REQUIRE = re.compile(r"^\s*require\s+delta\s*>=", re.MULTILINE)


def pytest_addoption(parser) -> None:
    group = parser.getgroup("stlc")
    group.addoption("--stlc", action="store_true", default=False,
                    help="collect *.stl specs with a `require` line as tests")
    parser.addini("stlc", "collect *.stl specs with a `require` line as tests", type="bool", default=False)
    parser.addini("stlc_trials", "Monte Carlo trials per spec (default 1000)", default="1000")
    parser.addini("stlc_falsify_evaluations", "falsification budget in simulations (default: stlc's, 30,000)",
                  default="")
    parser.addini("stlc_falsify_budget", "a wall-clock cap on falsification in seconds (default: stlc's)",
                  default="")


def _enabled(config) -> bool:
    return bool(config.getoption("stlc") or config.getini("stlc"))


def pytest_collect_file(parent, file_path):
    if file_path.suffix == ".stl" and _enabled(parent.config):
        try:
            text = file_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return None
        if _REQUIRE.search(text):
            return StlcFile.from_parent(parent, path=file_path)
    return None


class StlcFile(pytest.File):
    def collect(self):
        yield StlcItem.from_parent(self, name=f"certify[{self.path.stem}]")


class StlcFailure(Exception):
    pass


class StlcItem(pytest.Item):
    def runtest(self) -> None:
        from .api import check

        cfg = self.config
        evals, cap = str(cfg.getini("stlc_falsify_evaluations")).strip(), str(cfg.getini("stlc_falsify_budget")).strip()
        cert = check(str(self.path), trials=int(cfg.getini("stlc_trials")),
                     falsify_evaluations=int(evals) if evals else None,
                     falsify_budget=float(cap) if cap else None)
        self.user_properties.append(("verdict", cert.verdict))
        self.user_properties.append(("delta", cert.delta))
        if not cert.passed:
            from .report import format_summary
            from .report.explain import verdict_label

            doc = cert.to_json()
            # the first line says what failed (e.g. BELOW REQUIREMENT (certified 0.2045 < 0.5)), the summary why
            raise StlcFailure(f"{self.path.name}: {verdict_label(doc, plain=True)}\n{format_summary(doc)}")

    def repr_failure(self, excinfo, style=None):
        from .errors import StlcError

        if isinstance(excinfo.value, (StlcFailure, StlcError)):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style=style)

    def reportinfo(self):
        return self.path, 0, f"stlc check {self.path.name}"
