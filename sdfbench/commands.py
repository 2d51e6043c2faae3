"""Subcommands beyond render and rays, registered with `cli.command`."""

from __future__ import annotations

import sys

from . import fileio
from .cli import bundled_scenes, command, load_scene, parse_size
from .errors import InputError


def _res(text, flag="--res"):
    from .params import PARAMS
    try:
        v = int(text)
    except ValueError:
        raise InputError(flag, "", f"expected an integer, got {text!r}") from None
    return PARAMS["res"].check(v, "", flag)


@command
def _reference(sub):
    p = sub.add_parser("reference", help="marching cubes + Embree reference frame with error bounds")
    p.add_argument("scene")
    p.add_argument("--res", help="samples along the longest axis (default: from the scene's smallest feature)")
    p.add_argument("--size", help="WxH (default: the scene's camera size)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_reference)


def cmd_reference(args) -> int:
    from .reference import reference_frame
    scene = load_scene(args.scene)
    res = _res(args.res) if args.res else None
    fr = reference_frame(scene, res, size=parse_size(args.size))
    fr.save(args.out)
    m, t, c = fr.meta["mesh"], fr.meta["timings"], fr.meta["certificate"]
    print(f"{scene.name} reference: res {fr.meta['params']['res']} (h {fr.meta['voxel']:.4g}), "
          f"{m['faces']} faces, watertight {m['watertight']}, outward {m['outward']}")
    print(f"  sampling {t['sampling_s']:.2f} s, marching cubes {t['marching_cubes_s']:.2f} s, "
          f"BVH {t['bvh_build_s']:.2f} s, ray cast {t['ray_cast_s']:.3f} s ({t['rays_per_s'] / 1e6:.2f} Mrays/s)")
    print(f"  certificate: {fileio.dumps(c)}")
    print(f"  -> {args.out}")
    return 0


@command
def _golden(sub):
    p = sub.add_parser("golden", help="rebuild the golden references in reference/")
    p.add_argument("scenes", nargs="*")
    p.set_defaults(func=cmd_golden)


def cmd_golden(args) -> int:
    from tqdm import tqdm
    from .golden import REFERENCE_DIR, build_golden
    paths = args.scenes or bundled_scenes()
    scenes = [load_scene(p) for p in paths]  # validate all before writing any
    for sc in tqdm(scenes, desc="golden references", file=sys.stderr, disable=None):
        fr = build_golden(sc)
        tqdm.write(f"{sc.name}: res {fr.meta['params']['res']}, {fr.meta['size'][0]}x{fr.meta['size'][1]}, "
                   f"certificate {fr.meta['certificate']['kind']}", file=sys.stderr)
    print(f"golden references -> {REFERENCE_DIR}")
    return 0


@command
def _compare(sub):
    p = sub.add_parser("compare", help="metrics of a test frame against a reference frame")
    p.add_argument("test")
    p.add_argument("ref")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    from .frame import Frame
    from .metrics import compare
    t, r = Frame.load(args.test), Frame.load(args.ref)
    if t.shape != r.shape:
        raise InputError(args.test, "depth", f"shape {t.shape} differs from the reference's {r.shape}")
    m = compare(t, r)
    print(fileio.dumps(m.to_dict()) if args.json else m.table())
    return 0


@command
def _grid(sub):
    p = sub.add_parser("grid", help="the distance grid file (danielsson, exact or sampled)")
    p.add_argument("scene")
    p.add_argument("--res", required=True)
    p.add_argument("--method", default="danielsson", choices=("danielsson", "exact", "sampled"))
    p.add_argument("--variant", default="full", choices=("full", "paper"),
                   help="danielsson: full passes, or the method's simplified two-pass window")
    p.add_argument("--cube", action="store_true", help="an N^3 cube around the bounds (as the method's Table 1)")
    p.add_argument("--device")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_grid)


def cmd_grid(args) -> int:
    from .distance import distance_grid
    scene = load_scene(args.scene)
    g = distance_grid(scene, _res(args.res), method=args.method, variant=args.variant, cube=args.cube,
                      device=args.device)
    g.save(args.out)
    t = g.meta["timings"]
    print(f"{scene.name} {args.method}: {'x'.join(map(str, g.distance.shape))}, h {g.spacing:.4g}, "
          f"sampling {t['sampling_s']:.2f} s, transform {t['transform_s']:.2f} s -> {args.out}")
    return 0
