"""Packaged data files: the grammar, built-in models, report templates, examples.

In a built wheel the top-level folders ``grammar/``, ``models/``, ``reports/templates/`` and
``examples/`` are installed as ``stlc/_data/...`` (see ``pyproject.toml``) and read with
:mod:`importlib.resources`.  In a source checkout that was not built, they are read from the
repository next to the package.  :func:`origin` says which one was used, so the packaging test can
insist on the packaged copy.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_KINDS = {"grammar": "grammar", "models": "models", "templates": "reports/templates", "examples": "examples"}


def _packaged(kind: str):
    return resources.files("stlc").joinpath("_data").joinpath(kind)


def origin() -> str:
    """``"package"`` when data comes from the installed package, else ``"checkout"``."""
    return "package" if _packaged("grammar").is_dir() else "checkout"


def data_dir(kind: str):
    """A Traversable for one data folder: ``grammar``, ``models``, ``templates`` or ``examples``."""
    if kind not in _KINDS:
        raise KeyError(kind)
    packaged = _packaged(kind)
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / _KINDS[kind]


def read_text(kind: str, name: str) -> str:
    return data_dir(kind).joinpath(name).read_text(encoding="utf-8")


def list_names(kind: str, suffix: str = "") -> list[str]:
    d = data_dir(kind)
    return sorted(p.name for p in d.iterdir() if p.name.endswith(suffix) and not p.name.startswith("."))
