"""Scenes: the TOML loader and its schema, the node registry, method parameters, the camera,
grid sampling and the float64 evaluator.  Imports only the shared leaves."""

from .model import Scene, from_dict, load

__all__ = ["Scene", "from_dict", "load"]
