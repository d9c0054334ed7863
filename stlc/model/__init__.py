"""Plants and controllers: YAML and Python models, LQR / linear / expression controllers.

``load_model(name_or_path) -> Model`` resolves a built-in name, a YAML path, ``file.py:NAME``
or an ``stlc.models`` entry point (see :mod:`stlc.model.registry`).
"""

from __future__ import annotations

from .registry import builtin_names, builtin_summaries, entry_point_names, load_model, python_model
from .schema import Controller, Input, Model, State, format_path, load_yaml_model, model_from_text

__all__ = [
    "Model",
    "State",
    "Input",
    "Controller",
    "load_model",
    "load_yaml_model",
    "model_from_text",
    "python_model",
    "builtin_names",
    "builtin_summaries",
    "entry_point_names",
    "format_path",
]
