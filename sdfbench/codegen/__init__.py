"""Code generation: the scene's node tree written as OpenCL C (`emit_scene`), through the OpenCL
backend of the node math (`writer.CLWriter`).  Only the scene's nodes, only numbers: no user text."""

from .emit import SceneCode, emit_scene

__all__ = ["SceneCode", "emit_scene"]
