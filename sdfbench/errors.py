"""Errors that the command line turns into exit codes.

`InputError` is bad input (a scene file, an argument): exit status 2 and one line
``sdfbench: error: <file>: <key path>: <what is wrong>``.  Everything else is exit 1.
"""

from __future__ import annotations


class InputError(Exception):
    """Bad input, named by file and key path.

    Parameters
    ----------
    source : str
        The file (or ``"argument"``/``"--flag"`` for command-line input).
    key : str
        Dotted key path inside the source, e.g. ``shape.children[1].radius``; may be empty.
    message : str
        What is wrong, in words.
    """

    def __init__(self, source: str, key: str, message: str):
        self.source = str(source)
        self.key = key
        self.message = message
        super().__init__(self.line())

    def line(self) -> str:
        parts = [self.source]
        if self.key:
            parts.append(self.key)
        parts.append(self.message)
        return ": ".join(parts)


class DeviceError(RuntimeError):
    """No usable OpenCL device, or a kernel that failed to build (exit status 1)."""


class SdfbenchWarning(UserWarning):
    """Something the user should know that does not stop the run (the command line prints each
    once, as one ``sdfbench: warning:`` line after the command's output)."""
