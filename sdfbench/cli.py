"""The `sdfbench` command line (DESIGN.md, Command line).

Exit status 0 on success, 2 on bad input (one line ``sdfbench: error: <file>: <key>: <what>``
on stderr, no traceback unless --debug, no output written), 1 on anything else.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import params as P
from .errors import DeviceError, InputError
from .versions import __version__

SCENES_DIR = Path(__file__).resolve().parent.parent / "scenes"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors are bad input too: one line, exit 2
        raise InputError("arguments", "", message)


def out_file(flag: str):
    """argparse `type` for an output file: checked when the arguments are parsed, before any work
    (`fileio.check_file_target`: never a symlink, a device, a FIFO or a directory)."""
    def check(text: str):
        from .fileio import check_file_target
        return str(check_file_target(text, flag))
    return check


def bundled_scenes() -> list[Path]:
    """The bundled scene files (the default of every command without a scene argument)."""
    return sorted(SCENES_DIR.glob("*.toml"))


def parse_size(text: str | None, flag="--size"):
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(flag, "", f"expected WxH such as 640x480, got {text!r}") from None
    from .scene import MAX_PIXELS, MAX_SIDE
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
    for name, p in P.PARAMS.items():
        ap.add_argument(p.flag, dest=f"param_{name}", default=None, metavar=name.upper(),
                        help=f"{p.doc} (default {p.default})")


def param_overrides(args) -> dict:
    out = {}
    for name in P.PARAMS:
        text = getattr(args, f"param_{name}", None)
        if text is not None:
            out[name] = _param_value(name, text)
    return out


def load_scene(path):
    from .scene import load
    return load(path)


def cmd_render(args) -> int:
    from .images import write_frame_pngs
    from .tracers import render
    scene = load_scene(args.scene)
    over = param_overrides(args)
    unknown = [k for k in over if k not in P.METHODS[args.method]]
    if unknown:
        raise InputError(P.PARAMS[unknown[0]].flag, "", f"not a parameter of method {args.method!r}")
    frame = render(scene, args.method, size=parse_size(args.size), device=args.device, **over)
    frame.save(args.out)
    if args.png:
        write_frame_pngs(frame, args.png, f"{scene.name}.{args.method}")
    c = frame.status_counts()
    t = frame.meta["timings"]
    traced = frame.steps[frame.steps > 0]  # as compare's `steps`: rays that evaluated f at all
    print(f"{scene.name} {args.method}: {frame.shape[1]}x{frame.shape[0]}, "
          + ", ".join(f"{k} {v}" for k, v in c.items() if v)
          + f"; steps per traced ray mean {traced.mean() if traced.size else 0:.1f} max {frame.steps.max()}"
          + f"; kernel {t['kernel_ms']:.2f} ms -> {args.out}")
    return 0


def cmd_rays(args) -> int:
    import numpy as np
    from . import fileio
    scene = load_scene(args.scene)
    cam = scene.camera.with_size(parse_size(args.size))
    o, d = cam.rays(np.float32)
    meta = {"scene": scene.name, "scene_hash": scene.hash, "size": list(cam.size),
            "camera": {k: v for k, v in cam.__dict__.items()}, "bounds": scene.bounds.tolist()}
    fileio.write_npz(args.out, {"origins": o, "directions": d, "meta": np.array(fileio.dumps(meta))})
    print(f"{cam.width}x{cam.height} rays -> {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="sdfbench", description="Accuracy and speed of sphere tracing implicit surfaces.")
    ap.add_argument("--version", action="version", version=f"sdfbench {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("render", help="trace one frame")
    r.add_argument("scene")
    r.add_argument("--method", default="sphere", choices=P.TRACER_METHODS)
    r.add_argument("--out", required=True, type=out_file("--out"), help="Frame file (.npz)")
    r.add_argument("--png", metavar="DIR", help="also write depth, normal and steps PNGs here")
    r.add_argument("--size", help="WxH (default: the scene's camera size)")
    r.add_argument("--device", help="OpenCL device: 'p:d' indices or a name substring (default PoCL CPU)")
    add_param_flags(r)
    r.set_defaults(func=cmd_render)

    y = sub.add_parser("rays", help="export the camera's rays for other renderers")
    y.add_argument("scene")
    y.add_argument("--out", required=True, type=out_file("--out"), help="rays file (.npz): origins, directions, meta")
    y.add_argument("--size")
    y.set_defaults(func=cmd_rays)

    for register in _EXTRA:
        register(sub)
    return ap


_EXTRA: list = []  # other modules add their subcommands here (see `command`)


def command(fn):
    """Register a function that adds a subcommand to the parser."""
    _EXTRA.append(fn)
    return fn


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        from . import commands  # noqa: F401  (registers the other subcommands)
        args = build_parser().parse_args(argv)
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
        print(f"sdfbench: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
