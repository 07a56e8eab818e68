"""One registry of named models: the built-in models by name (command line, studies), model
classes by name (rebuilding a saved branch's model from its record), and user classes added
with :func:`register_model_class`."""

from __future__ import annotations

from typing import Callable

from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.system import System
from casquealer.models.brake import BrakeModel, EmbeddedBrakeModel
from casquealer.models.joints.laws import PAPER_JOINTS
from casquealer.models.matrix_model import MatrixModel
from casquealer.models.oscillators import BautinOscillator, VanDerPol

__all__ = ["MODELS", "model_names", "named_model", "register_model_class", "model_from_record"]

#: built-in models by name: the paper's brake model with each of its joints, and two oscillators
MODELS: dict[str, Callable[..., System]] = {
    **{name: (lambda name=name, **p: BrakeModel.paper(name, **p)) for name in PAPER_JOINTS},
    "vanderpol": lambda **p: VanDerPol(**p),
    "bautin": lambda **p: BautinOscillator(**p),
}

_CLASSES: dict[str, type[System]] = {cls.__name__: cls for cls in (BrakeModel, EmbeddedBrakeModel, MatrixModel,
                                                                   VanDerPol, BautinOscillator)}


def model_names() -> list[str]:
    """Names of the built-in models."""
    return list(MODELS)


def named_model(name: str, **params: float) -> System:
    """A built-in model by name with parameter overrides."""
    if name not in MODELS:
        raise ParameterError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return MODELS[name](**params)


def register_model_class(cls: type) -> type:
    """Make a :class:`~casquealer.core.system.System` subclass rebuildable from saved results (its
    ``from_record`` classmethod is used). Usable as a class decorator."""
    if not (isinstance(cls, type) and issubclass(cls, System)):
        raise ParameterError(f"register_model_class needs a System subclass, got {cls!r}")
    _CLASSES[cls.__name__] = cls
    return cls


def model_from_record(record: dict | None) -> System:
    """The model a :meth:`System.record` describes; CasquealerError when its class is not known
    here (register it with :func:`register_model_class`, or give the model)."""
    if not record or record.get("class") not in _CLASSES:
        name = (record or {}).get("class")
        raise CasquealerError(f"cannot rebuild a model of class {name!r} from its record (known: "
                              f"{', '.join(sorted(_CLASSES))}); register the class with "
                              f"casquealer.register_model_class or give the model")
    return _CLASSES[record["class"]].from_record(record)
