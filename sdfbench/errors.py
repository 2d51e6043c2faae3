"""Errors that the command line turns into exit codes.

`InputError` is bad input (a scene file, an argument): exit status 2 and one line
``sdfbench: error: <file>: <key path>: <what is wrong>``.  `Terminated` is SIGTERM, handled as an
interrupt (exit status 143).  Everything else is exit 1.  Each error is one line whatever its text
holds (`one_line`), and survives pickling, so a worker process can raise it to its parent.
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

    def __reduce__(self):  # pickled with its three parts (the default would pass only the line)
        return (type(self), (self.source, self.key, self.message))

    def line(self) -> str:
        parts = [self.source]
        if self.key:
            parts.append(self.key)
        parts.append(self.message)
        return one_line(": ".join(parts))


class DeviceError(RuntimeError):
    """No usable OpenCL device, or a kernel that failed to build (exit status 1)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is (the command line installs the handler): an interrupt
    like Ctrl-C, so the same clean-up runs (workers ended, temps removed), then exit status 143."""


class SdfbenchWarning(UserWarning):
    """Something the user should know that does not stop the run (the command line prints each
    once, as one ``sdfbench: warning:`` line after the command's output)."""


# Characters that user text must not send raw to a terminal (docs/design.md, Files, places and
# user text): C0 and C1 controls (ESC starts the sequences that retitle or clear a terminal, BEL
# rings it) and the bidirectional overrides, all but newline, tab and carriage return (progress
# bars use those).
_CONTROL = "".join(
    chr(c)
    for c in [
        *range(0x00, 0x09),
        0x0B,
        0x0C,
        *range(0x0E, 0x20),
        *range(0x7F, 0xA0),
        0x200E,
        0x200F,
        *range(0x202A, 0x202F),
        *range(0x2066, 0x206A),
    ]
)
_ESCAPES = {
    ord(c): (f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}") for c in _CONTROL
}
# A file name that is not valid UTF-8 reaches Python with each undecodable byte as a lone surrogate
# (U+DC80..U+DCFF, PEP 383): no text encoding can write it, so it is shown as the byte's escape
_BYTES = {c: f"\\x{c - 0xDC00:02x}" for c in range(0xDC80, 0xDD00)}
_PRINTABLE = {**_ESCAPES, **_BYTES}
_LINE_BREAKS = {ord("\n"): "\\n", ord("\r"): "\\r"}


def undecodable_escaped(text: str) -> str:
    """`text` with the bytes a file name held that are not UTF-8 (lone surrogates) written as
    ``\\xNN``: what the system gave, shown readably, in any encoding."""
    return text.translate(_BYTES)


def printable(text: str) -> str:
    """`text` with every terminal control character written as its escape (``\\x1b``), and any
    undecodable byte of a file name as ``\\xNN``."""
    return text.translate(_PRINTABLE)


def one_line(text: str) -> str:
    """`text` as one line: line breaks (a newline in a file name) written as ``\\n`` and ``\\r``."""
    return text.translate(_LINE_BREAKS)
