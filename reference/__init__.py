"""The golden references, shipped as package data (sdfbench.references); written only by `sdfbench golden` (see sdfbench/paths.py)."""
