"""Packages: the code's are found; the bundled scenes and golden references stay at the
repository's top level (``scenes/``, ``reference/``) and ship inside the wheel as the packages
``sdfbench.scenes`` and ``sdfbench.references`` (``package-dir`` in pyproject.toml)."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["sdfbench", "sdfbench.*"])
    + ["sdfbench.scenes", "sdfbench.references"]
)
