"""The dynamic models by name: what ``--plant`` and ``--controller`` choose from."""

from __future__ import annotations

from collections.abc import Sequence

from twin.model.dynamics import Model
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

__all__ = ["MODELS", "make_model"]


MODELS: dict[str, type[Model]] = {"paper": PaperModel, "exact": ExactModel}


def make_model(name: str, params: RobotParams | Sequence[RobotParams] = RobotParams()) -> Model:
    """The dynamic model called ``name`` (a key of :data:`MODELS`) with these parameters."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(MODELS)}")
    return MODELS[name](params)
