"""The bundled scene files, shipped as package data (sdfbench.scenes); see sdfbench/paths.py."""
