"""The `sdfbench` command line (docs/design.md, Command line).

Exit status 0 on success, 2 on bad input (one line ``sdfbench: error: <file>: <key>: <what>``
on stderr, no traceback unless --debug, no output written), 1 on anything else (a system error,
``sdfbench: system error: <path>: <the system's words>``, one line too), 130 on Ctrl-C and 143
on SIGTERM (workers ended, temps removed, as for Ctrl-C).
"""

from __future__ import annotations

import errno
import signal
import sys
import threading
import warnings

from ..errors import DeviceError, InputError, SdfbenchWarning, Terminated, one_line, printable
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
        text = printable(text)
        try:
            return self._raw.write(text)
        except UnicodeEncodeError:  # a terminal that takes less than the text (LC_ALL=C, ASCII)
            enc = self._raw.encoding or "ascii"
            return self._raw.write(text.encode(enc, "backslashreplace").decode(enc))

    def __getattr__(self, name):  # flush, isatty, fileno, encoding: the stream's own
        return getattr(self._raw, name)


def _terminate(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough: the clean-up runs undisturbed
    raise Terminated()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Printable(out), _Printable(err)
    here = threading.current_thread() is threading.main_thread()  # only there can it be handled
    term = signal.signal(signal.SIGTERM, _terminate) if here else None
    try:
        return _main(argv)
    finally:
        sys.stdout, sys.stderr = out, err
        if here:
            signal.signal(signal.SIGTERM, term)


def _main(argv) -> int:
    debug = "--debug" in argv
    with warnings.catch_warnings(record=True) as caught:
        # our own warnings are shown once each, after the output; the libraries' (PoCL's compiler
        # output, numpy's floating-point notes) only with --debug; none mixes into an error line
        warnings.simplefilter("always" if debug else "ignore")
        warnings.simplefilter("always", SdfbenchWarning)
        rc = _run(argv, debug)
    if rc != 2:
        for text in dict.fromkeys(one_line(str(w.message)) for w in caught):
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


def check_environment(args) -> None:
    """What a command takes from the environment, checked before any work, as its flags are: the
    device of every command that runs kernels (``--device``, else ``$SDFBENCH_DEVICE`` or
    ``$PYOPENCL_CTX``), the GL device of every command that runs GL, and the worker count of every
    command that has workers (``--jobs``, else ``$SDFBENCH_JOBS``).  The GL device and a user
    shader's time limit are passed on to GL workers through the environment."""
    import os

    if hasattr(args, "device"):
        from ..trace.runtime import select_device

        select_device(args.device)
    if hasattr(args, "gl_device"):  # the GL device too: named once, read by every GL worker
        from ..gl import device_spec, vendor_file

        vendor_file(args.gl_device)
        os.environ["SDFBENCH_GL_DEVICE"] = device_spec(args.gl_device)
    if getattr(args, "shader_timeout", None):  # users' GLSL: read by every GL wait of theirs
        os.environ["SDFBENCH_SHADER_TIMEOUT"] = repr(args.shader_timeout)
    elif hasattr(args, "shader_timeout"):
        from ..gl import user_timeout

        user_timeout()
    if getattr(args, "jobs", 0) is None:
        from ..workers import default_jobs

        args.jobs = default_jobs()


def os_error_line(e: OSError) -> str:
    """An OSError as one line: the path it names (the output's, where sdfbench's writers met it)
    and the system's words."""
    path = e.filename if e.filename is not None else ""
    return ": ".join(str(p) for p in (path, e.strerror or e) if str(p))


def _run(argv, debug: bool) -> int:
    try:
        args = build_parser().parse_args(argv)
        check_outputs_are_not_inputs(args)
        check_environment(args)
        return int(args.func(args) or 0)
    except InputError as e:
        if debug:
            raise
        print(f"sdfbench: error: {e.line()}", file=sys.stderr)
        return 2
    except DeviceError as e:
        if debug:
            raise
        print(f"sdfbench: device error: {one_line(str(e))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:
        if isinstance(e, Terminated):
            print("sdfbench: terminated", file=sys.stderr)
            return 128 + signal.SIGTERM
        print("sdfbench: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except OSError as e:
        if debug:
            raise
        if e.errno in BAD_PATH_ERRNOS:
            # a path the user gave that the system refuses (too long, a loop of links): bad input
            print(f"sdfbench: error: {one_line(os_error_line(e))}", file=sys.stderr)
            return 2
        print(f"sdfbench: system error: {one_line(os_error_line(e))}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001
        if debug:
            raise
        print(
            f"sdfbench: internal error: {type(e).__name__}: {one_line(str(e))} "
            "(run with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
