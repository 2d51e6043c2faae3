"""Argument helpers shared by the commands: sizes, method parameters as flags, output paths
checked at parse time (before any work), scenes."""

from __future__ import annotations

import argparse

from ..errors import InputError
from ..scene import params as P


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every flag's default in its help (unless it has none, or the help already says it)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in h:
            return h
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kw)

    def error(self, message):  # argparse's own errors are bad input too: one line, exit 2
        raise InputError("arguments", "", message)


def out_file(flag: str):
    """argparse `type` for an output file: checked when the arguments are parsed, before any work
    (`fileio.check_file_target`: never a symlink, a device, a FIFO or a directory)."""

    def check(text: str):
        from ..fileio import check_file_target

        return str(check_file_target(text, flag))

    return check


def out_folder(flag: str):
    """argparse `type` for an output folder (`fileio.check_folder_target`: new, empty or one
    sdfbench wrote), checked when the arguments are parsed."""

    def check(text: str):
        from ..fileio import check_folder_target

        return str(check_folder_target(text, flag))

    return check


def image_width(flag: str):
    """argparse `type` for an image width in pixels, 1..MAX_SIDE."""

    def check(text: str) -> int:
        from ..scene.model import MAX_SIDE

        try:
            w = int(text)
        except ValueError:
            raise InputError(flag, "", f"expected a whole number of pixels, got {text!r}") from None
        if not 1 <= w <= MAX_SIDE:
            raise InputError(flag, "", f"{w}: expected 1..{MAX_SIDE}")
        return w

    return check


def job_count(flag: str):
    """argparse `type` for a number of worker processes (`workers.check_jobs`)."""

    def check(text: str) -> int:
        from ..workers import check_jobs

        return check_jobs(text, flag)

    return check


def parse_size(text: str | None, flag="--size"):
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(flag, "", f"expected WxH such as 640x480, got {text!r}") from None
    from ..scene.model import MAX_PIXELS, MAX_SIDE

    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE) or w * h > MAX_PIXELS:
        raise InputError(flag, "", f"{w}x{h}: each side 1..{MAX_SIDE}, at most {MAX_PIXELS} pixels")
    return (w, h)


def _param_value(name: str, text: str):
    """Parse a flag's text with the parameter's own checker (the one scene files use)."""
    p = P.PARAMS[name]
    for conv in (int, float):
        try:
            v = conv(text)
            break
        except ValueError:
            v = text
    if isinstance(p.default, float) and isinstance(v, int):
        v = float(v)
    return p.check(v, "", p.flag)


def add_param_flags(ap: argparse.ArgumentParser) -> None:
    """One flag per method parameter, its help from the parameter table: what it does, its
    default and, for a choice, the values it takes."""
    for name, p in P.PARAMS.items():
        options = getattr(p.check, "options", None)
        ap.add_argument(
            p.flag,
            dest=f"param_{name}",
            default=None,
            metavar=name.upper(),
            help=f"{p.doc} (default {p.default}"
            + (f"; one of {', '.join(map(str, options))})" if options else ")"),
        )


def param_overrides(args) -> dict:
    out = {}
    for name in P.PARAMS:
        text = getattr(args, f"param_{name}", None)
        if text is not None:
            out[name] = _param_value(name, text)
    return out


def load_results(path, use, what: str) -> dict:
    """A JSON results file (bench's results.json, table's table.json) read for `use`, a function
    that consumes it (its formatter): `InputError` naming the file if it is unreadable, not UTF-8,
    not a JSON object, or lacks what `use` needs (incomplete, damaged, another tool's file)."""
    from ..fileio import loads_json, read_input

    src = str(path)
    data = loads_json(
        read_input(path, "results file"), src
    )  # a regular file of bounded size, bounded nesting
    if not isinstance(data, dict):
        raise InputError(src, "", f"expected a JSON object ({what}), got {type(data).__name__}")
    try:
        use(data)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, ZeroDivisionError) as e:
        raise InputError(src, "", f"not a complete {what} ({type(e).__name__}: {e})") from None
    return data


def load_scene(path):
    from ..scene.model import load

    return load(path)
