"""Comparison of a test frame with a reference frame: the metrics (`compare`) and the checks
(`assert_frame_close`).  Imports only the shared leaves: any renderer's frame can be judged."""

from .metrics import Metrics, compare

__all__ = ["Metrics", "compare"]
