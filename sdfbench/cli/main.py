"""The `sdfbench` command line (docs/design.md, Command line).

Exit status 0 on success, 2 on bad input (one line ``sdfbench: error: <file>: <key>: <what>``
on stderr, no traceback unless --debug, no output written), 1 on anything else.
"""

from __future__ import annotations

import errno
import sys
import warnings

from ..errors import DeviceError, InputError, SdfbenchWarning, printable
from ..versions import __version__
from .args import Parser
from .commands import COMMANDS


def build_parser() -> Parser:
    ap = Parser(
        prog="sdfbench", description="Accuracy and speed of sphere tracing implicit surfaces."
    )
    ap.add_argument("--version", action="version", version=f"sdfbench {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in COMMANDS.values():
        add(sub)
    return ap


class _Printable:
    """A text stream that writes user text with its terminal control characters escaped
    (`errors.printable`): what a command prints cannot retitle or clear the user's terminal."""

    def __init__(self, raw):
        self._raw = raw

    def write(self, text: str) -> int:
        return self._raw.write(printable(text))

    def __getattr__(self, name):  # flush, isatty, fileno, encoding: the stream's own
        return getattr(self._raw, name)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Printable(out), _Printable(err)
    try:
        return _main(argv)
    finally:
        sys.stdout, sys.stderr = out, err


def _main(argv) -> int:
    debug = "--debug" in argv
    with warnings.catch_warnings(record=True) as caught:
        # our own warnings are shown once each, after the output; the libraries' (PoCL's compiler
        # output, numpy's floating-point notes) only with --debug; none mixes into an error line
        warnings.simplefilter("always" if debug else "ignore")
        warnings.simplefilter("always", SdfbenchWarning)
        rc = _run(argv, debug)
    if rc != 2:
        for text in dict.fromkeys(str(w.message).replace("\n", " ") for w in caught):
            print(f"sdfbench: warning: {text}", file=sys.stderr)
    return rc


# the arguments that name a command's inputs and its file outputs (folder outputs keep every
# file in them that sdfbench did not write: fileio.atomic_folder)
INPUT_ARGS = ("scene", "scenes", "test", "ref", "sweep", "baseline")
FILE_OUTPUT_ARGS = {"out": "--out", "plot": "--plot"}
# OSErrors that say a path the user gave cannot be used as written (too long, a loop of links):
# bad input (exit 2), not an internal error
BAD_PATH_ERRNOS = {errno.ENAMETOOLONG, errno.ELOOP}


def check_outputs_are_not_inputs(args) -> None:
    """`InputError` before any work where an output file is one of the command's own inputs
    (``render in.toml --out in.toml`` would replace the scene with a frame)."""
    import os

    inputs = []
    for name in INPUT_ARGS:
        v = getattr(args, name, None)
        inputs += [str(x) for x in (v if isinstance(v, list) else [v]) if x]
    for name, flag in FILE_OUTPUT_ARGS.items():
        out = getattr(args, name, None)
        if not out or not os.path.isfile(out):
            continue
        for given in inputs:
            try:
                same = os.path.samefile(out, given)
            except OSError:
                continue
            if same:
                raise InputError(
                    flag,
                    "",
                    f"{out} is also this command's input ({given}); "
                    "writing there would replace it: give another output path",
                )


def _run(argv, debug: bool) -> int:
    try:
        args = build_parser().parse_args(argv)
        check_outputs_are_not_inputs(args)
        if hasattr(
            args, "device"
        ):  # every command that runs kernels: the device is found before any work
            from ..trace.runtime import select_device

            select_device(args.device)
        if hasattr(args, "gl_device"):  # the GL device too: named once, read by every GL worker
            import os

            from ..gl import device_spec, vendor_file

            vendor_file(args.gl_device)
            os.environ["SDFBENCH_GL_DEVICE"] = device_spec(args.gl_device)
        if getattr(args, "shader_timeout", None):  # users' GLSL: read by every GL wait of theirs
            import os

            os.environ["SDFBENCH_SHADER_TIMEOUT"] = repr(args.shader_timeout)
        return int(args.func(args) or 0)
    except InputError as e:
        if debug:
            raise
        print(f"sdfbench: error: {e.line()}", file=sys.stderr)
        return 2
    except DeviceError as e:
        if debug:
            raise
        print(f"sdfbench: device error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sdfbench: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001
        if debug:
            raise
        if isinstance(e, OSError) and e.errno in BAD_PATH_ERRNOS:
            # a path the user gave that the system refuses (too long, a loop of links): bad input
            print(f"sdfbench: error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
            return 2
        print(
            f"sdfbench: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
