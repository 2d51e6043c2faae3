"""The subcommands: for each, a function that adds its parser and a function that runs it, and
`COMMANDS`, the one ordered table of them that `sdfbench.cli.main` reads.  Each command imports
the stages it needs when it runs, so ``sdfbench --help`` imports none of them."""

from __future__ import annotations

import sys

from .. import fileio
from ..errors import InputError
from ..methods import METHODS, TRACERS
from ..paths import bundled_scene, bundled_scenes
from ..scene import params as P
from ..workers import default_jobs
from .args import (
    add_param_flags,
    image_width,
    job_count,
    load_results,
    load_scene,
    out_file,
    out_folder,
    param_overrides,
    parse_size,
)


def _res(text, flag="--res"):
    from ..scene.params import PARAMS

    try:
        v = int(text)
    except ValueError:
        raise InputError(flag, "", f"expected an integer, got {text!r}") from None
    return PARAMS["res"].check(v, "", flag)


DEVICE_HELP = (
    "OpenCL device: 'p:d' indices or a name substring such as 'pocl' or 'nvidia' "
    "(default: $SDFBENCH_DEVICE, $PYOPENCL_CTX, else PoCL's CPU device)"
)


GL_DEVICE_HELP = (
    "GL device of --backend glsl: mesa (Mesa's llvmpipe, the default), an EGL vendor's name such "
    "as nvidia, a vendor file (.json), or system (EGL's choice) (default: $SDFBENCH_GL_DEVICE)"
)


SHADER_TIMEOUT_HELP = (
    "seconds a user's GLSL (a glsl map, a --shader raymarcher) may take to compile or in one "
    "dispatch before it is stopped (default: $SDFBENCH_SHADER_TIMEOUT, else 30)"
)


def _seconds(text):
    from ..gl import seconds

    return seconds(text, "--shader-timeout")


def _render(sub):
    r = sub.add_parser("render", help="trace one frame")
    r.add_argument("scene", help="scene file (.toml)")
    r.add_argument(
        "--method",
        default="sphere",
        choices=TRACERS + ("mitsuba",),
        help="the tracer (sdfbench/methods.py), or the Mitsuba 3 peer (the mesh peer is `sdfbench reference`)",
    )
    r.add_argument("--out", required=True, type=out_file("--out"), help="Frame file (.npz)")
    r.add_argument(
        "--png",
        metavar="DIR",
        type=out_folder("--png"),
        help="also write depth, normal and steps PNGs into this folder (new, or one sdfbench wrote)",
    )
    r.add_argument("--size", help="WxH (default: the scene's camera size)")
    r.add_argument("--device", help=DEVICE_HELP)
    r.add_argument("--gl-device", help=GL_DEVICE_HELP)
    r.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    add_param_flags(r)
    r.set_defaults(func=cmd_render)


def _rays(sub):
    y = sub.add_parser("rays", help="export the camera's rays for other renderers")
    y.add_argument("scene", help="scene file (.toml)")
    y.add_argument(
        "--out",
        required=True,
        type=out_file("--out"),
        help="rays file (.npz): origins, directions, meta",
    )
    y.add_argument(
        "--size",
        help="WxH (default: the scene's camera size, that of its golden reference, so "
        "that a frame rendered on these rays compares with the shipped reference at once)",
    )
    y.add_argument(
        "--dtype",
        choices=("float32", "float64"),
        default="float32",
        help="the rays' precision (float64 for a double renderer: float32 rays floor its error at "
        "about 1e-7 of the scene's distance)",
    )
    y.set_defaults(func=cmd_rays)


def cmd_render(args) -> int:
    from ..report.images import write_frame_pngs
    from ..trace import render

    scene = load_scene(args.scene)
    over = param_overrides(args)
    unknown = [k for k in over if k not in METHODS[args.method].params]
    if unknown:
        raise InputError(
            P.PARAMS[unknown[0]].flag, "", f"not a parameter of method {args.method!r}"
        )
    if METHODS[args.method].peer == "mitsuba":
        from ..trace.mitsuba import render_mitsuba

        frame = render_mitsuba(scene, size=parse_size(args.size), device=args.device, **over)
    else:
        frame = render(scene, args.method, size=parse_size(args.size), device=args.device, **over)
    if args.png:  # the folder's other PNGs are kept: the new set is the old one plus these
        with fileio.atomic_folder(args.png, keep=True, what="--png") as tmp:
            write_frame_pngs(frame, tmp, f"{fileio.unique_name(scene.name)}.{args.method}")
    frame.save(args.out)
    c = frame.status_counts()
    t = frame.meta["timings"]
    traced = frame.steps[frame.steps > 0]  # as compare's `steps`: rays that evaluated f at all
    print(
        f"{scene.name} {args.method}: {frame.shape[1]}x{frame.shape[0]}, "
        + ", ".join(f"{k} {v}" for k, v in c.items() if v)
        + f"; steps per traced ray mean {traced.mean() if traced.size else 0:.1f} max {frame.steps.max()}"
        + f"; kernel {t['kernel_ms']:.2f} ms -> {args.out}"
    )
    return 0


def cmd_rays(args) -> int:
    import numpy as np

    from ..truth.golden import golden_size

    scene = load_scene(args.scene)
    cam = scene.camera.with_size(parse_size(args.size) or golden_size(scene))
    o, d = cam.rays(np.dtype(args.dtype).type)
    meta = {
        "scene": scene.name,
        "scene_hash": scene.hash,
        "size": list(cam.size),
        "dtype": args.dtype,
        "camera": {k: v for k, v in cam.__dict__.items()},
        "bounds": scene.bounds.tolist(),
    }
    fileio.write_npz(
        args.out, {"origins": o, "directions": d, "meta": np.array(fileio.dumps(meta))}
    )
    print(f"{cam.width}x{cam.height} rays -> {args.out}")
    return 0


def _reference(sub):
    p = sub.add_parser(
        "reference", help="marching cubes + Embree reference frame with error bounds"
    )
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument(
        "--res",
        help="samples along the longest axis (default: from the scene's smallest feature; "
        "without --res the shipped golden reference is used where it is of this size, and a built one is cached)",
    )
    p.add_argument("--size", help="WxH (default: the scene's camera size)")
    p.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    p.add_argument(
        "--out", required=True, type=out_file("--out"), help="reference Frame file (.npz)"
    )
    p.set_defaults(func=cmd_reference)


def cmd_reference(args) -> int:
    from ..paths import cache_dir
    from ..truth.golden import best_reference, golden_size
    from ..truth.reference import reference_frame

    scene = load_scene(args.scene)
    size = parse_size(args.size) or golden_size(scene)
    if args.res:
        fr, kind = reference_frame(scene, _res(args.res), size=size), "built"
    else:  # the shipped golden reference where there is one at this size, else built once and cached
        fr, kind = best_reference(scene, size)
    fr.save(args.out)
    print(
        {
            "golden": f"{scene.name}: the golden reference at {size[0]}x{size[1]} (shipped with sdfbench)",
            "fresh": f"{scene.name}: a reference at {size[0]}x{size[1]}, kept in the cache ({cache_dir()}) for next time",
            "built": f"{scene.name}: a reference at res {args.res}",
        }[kind]
    )
    m, t, c = fr.meta["mesh"], fr.meta["timings"], fr.meta["certificate"]
    print(
        f"{scene.name} reference: res {fr.meta['params']['res']} (h {fr.meta['voxel']:.4g}), "
        f"{m['faces']} faces, watertight {m['watertight']}, outward {m['outward']}"
    )
    print(
        f"  sampling {t['sampling_s']:.2f} s, marching cubes {t['marching_cubes_s']:.2f} s, "
        f"BVH {t['bvh_build_s']:.2f} s, ray cast {t['ray_cast_s']:.3f} s ({t['rays_per_s'] / 1e6:.2f} Mrays/s)"
    )
    print(f"  certificate: {fileio.dumps(c)}")
    print(f"  -> {args.out}")
    return 0


def _golden(sub):
    p = sub.add_parser("golden", help="rebuild the golden references in reference/")
    p.add_argument("scenes", nargs="*", help="scene files (default: the bundled scenes)")
    p.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    p.set_defaults(func=cmd_golden)


def cmd_golden(args) -> int:
    from ..paths import golden_dir
    from ..progress import bar as progress_bar
    from ..truth.golden import build_golden, check_targets

    paths = args.scenes or bundled_scenes()
    scenes = [load_scene(p) for p in paths]  # validate all before writing any
    unique_scene_names(scenes)
    check_targets(scenes)  # and every file it replaces, before building any
    bar = progress_bar(len(scenes), "golden references")
    for sc in scenes:
        bar.set_postfix_str(sc.name)
        fr = build_golden(sc)
        bar.update(1)
        bar.write(
            f"{sc.name}: res {fr.meta['params']['res']}, {fr.meta['size'][0]}x{fr.meta['size'][1]}, "
            f"certificate {fr.meta['certificate']['kind']} -> {fr.meta['golden_file']}",
            file=sys.stderr,
        )
    bar.close()
    print(f"golden references -> {golden_dir()}")
    return 0


def check_device(spec) -> None:
    """A --device that names no device is bad input before any work, not at the first kernel."""
    if spec is not None:
        from ..trace.runtime import select_device

        select_device(spec)


def unique_scene_names(scenes) -> None:
    """Two scenes of one name would share a golden entry, a report section, a result row: refused."""
    seen = {}
    for sc in scenes:
        if sc.name in seen:
            raise InputError(
                sc.path,
                "name",
                f"{sc.name!r} is also the name of {seen[sc.name]}: "
                "scene names must differ (set `name` in one of them)",
            )
        seen[sc.name] = sc.path


def _compare(sub):
    p = sub.add_parser("compare", help="metrics of a test frame against a reference frame")
    p.add_argument(
        "test", help="the frame to judge (.npz: depth, status or hit, normal; any renderer's)"
    )
    p.add_argument("ref", help="the reference frame (.npz), e.g. from `sdfbench reference`")
    p.add_argument(
        "--voxel",
        type=_positive("--voxel"),
        metavar="H",
        help="length of a voxel in scene units, for a reference that names none (default: the reference's)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=cmd_compare)


def _positive(flag):
    def check(text):
        try:
            v = float(text)
        except ValueError:
            raise InputError(flag, "", f"expected a positive number, got {text!r}") from None
        if not (v > 0 and v < float("inf")):
            raise InputError(flag, "", f"expected a positive finite number, got {text!r}")
        return v

    return check


def cmd_compare(args) -> int:
    from ..compare.metrics import check_pair, compare, reference_voxel
    from ..frame import Frame

    t, r = Frame.load(args.test), Frame.load(args.ref)
    check_pair(t, r, args.test, args.ref)
    m = compare(t, r, voxel=reference_voxel(r, args.voxel, args.ref))
    print(fileio.dumps(m.to_dict()) if args.json else m.table())
    return 0


def _grid(sub):
    p = sub.add_parser("grid", help="the distance grid file (danielsson, exact or sampled)")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument(
        "--res", required=True, help="samples along the longest axis of the padded bounds"
    )
    p.add_argument(
        "--method",
        default="danielsson",
        choices=("danielsson", "exact", "sampled"),
        help="what the grid holds: the vector transform, the exact EDT, or the scene's bound at the samples",
    )
    p.add_argument(
        "--variant",
        default="full",
        choices=("full", "paper"),
        help="danielsson: full passes, or the method's simplified two-pass window",
    )
    p.add_argument(
        "--cube",
        action="store_true",
        help="an N^3 cube around the bounds (as the method's Table 1)",
    )
    p.add_argument("--device", help=DEVICE_HELP)
    p.add_argument("--out", required=True, type=out_file("--out"), help="distance grid file (.npz)")
    p.set_defaults(func=cmd_grid)


def cmd_grid(args) -> int:
    from ..trace.distance import distance_grid

    scene = load_scene(args.scene)
    g = distance_grid(
        scene,
        _res(args.res),
        method=args.method,
        variant=args.variant,
        cube=args.cube,
        device=args.device,
    )
    g.save(args.out)
    t = g.meta["timings"]
    print(
        f"{scene.name} {args.method}: {'x'.join(map(str, g.distance.shape))}, h {g.spacing:.4g}, "
        f"sampling {t['sampling_s']:.2f} s, transform {t['transform_s']:.2f} s -> {args.out}"
    )
    return 0


def _int_list(text, flag):
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(flag, "", f"expected comma-separated integers, got {text!r}") from None
    if not vals:
        raise InputError(flag, "", "empty list")
    return vals


def _bounds_arg(text, flag="--adequate"):
    from ..metric_keys import UPPER_BOUNDED

    out = {}
    for part in filter(None, (text or "").split(",")):
        k, _, v = part.partition("=")
        if k not in UPPER_BOUNDED:
            raise InputError(flag, "", f"{k!r} is not a metric that takes an upper bound")
        try:
            out[k] = float(v)
        except ValueError:
            raise InputError(flag, "", f"{part!r}: expected KEY=NUMBER") from None
    return out


def _table(sub):
    p = sub.add_parser(
        "table", help="the method's Table 1: resolution x iterations, accuracy beside speed"
    )
    p.add_argument("scene", nargs="?", help="default: the bundled blob object (scenes/blobs.toml)")
    p.add_argument(
        "--res", default="64,128,256", help="grid resolutions, comma-separated (the table's rows)"
    )
    p.add_argument(
        "--iters",
        default="5,10,15,20",
        help="fixed iteration counts, comma-separated (its columns)",
    )
    p.add_argument("--size", default="1280x1024", help="frame WxH (the method measured 1280x1024)")
    p.add_argument(
        "--judge-size",
        metavar="WxH",
        help="judge accuracy at this size (default: --size; each size's certified reference is "
        "built once and cached, 2-3 minutes for the blobs at 1280x1024; the scene's camera "
        "size uses its golden reference)",
    )
    p.add_argument(
        "--cube", action="store_true", help="N^3 cube grids around the bounds, as the method used"
    )
    p.add_argument(
        "--repeats", type=int, default=5, help="timed launches per cell (median reported)"
    )
    p.add_argument(
        "--lanes",
        type=int,
        default=16,
        choices=(1, 8, 16),
        help="grid kernel: rays per work-item (packet form 16 or 8, default 16; 1: scalar)",
    )
    p.add_argument(
        "--resumes",
        type=int,
        default=0,
        help="grazing rays march again up to N times (default 0: the method as published)",
    )
    p.add_argument(
        "--adequate",
        help="KEY=V,... thresholds of the adequate flag (default in sdfbench/bench/table.py)",
    )
    p.add_argument(
        "--plot", metavar="PNG", type=out_file("--plot"), help="write the error-vs-time plot here"
    )
    p.add_argument("--device", help=DEVICE_HELP)
    p.add_argument("--gl-device", help=GL_DEVICE_HELP)
    p.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=cmd_table)


def cmd_table(args) -> int:
    from ..bench.table import format_table, plot_table, run_table
    from ..scene.params import PARAMS

    scene = load_scene(args.scene or bundled_scene("blobs"))
    res = [PARAMS["res"].check(r, "", "--res") for r in _int_list(args.res, "--res")]
    iters = [PARAMS["iters"].check(k, "", "--iters") for k in _int_list(args.iters, "--iters")]
    if args.repeats < 1:
        raise InputError("--repeats", "", "must be >= 1")
    resumes = PARAMS["resumes"].check(args.resumes, "", "--resumes")
    result = run_table(
        scene,
        res,
        iters,
        parse_size(args.size),
        cube=args.cube,
        repeats=args.repeats,
        adequate=_bounds_arg(args.adequate),
        device=args.device,
        progress=not args.json,
        lanes=args.lanes,
        resumes=resumes,
        accuracy_size=parse_size(args.judge_size, "--judge-size"),
    )
    if args.plot:
        fileio.write_bytes(args.plot, plot_table(result))
    print(fileio.dumps(result) if args.json else format_table(result))
    return 0


def _bench(sub):
    p = sub.add_parser("bench", help="speed/accuracy sweep of every method, Embree side by side")
    p.add_argument("scenes", nargs="*", help="scene files (default: the bundled scenes)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="the quick preset (well under a minute on 2 cores for a few scenes)",
    )
    p.add_argument(
        "--size",
        help="WxH, or 'auto': per scene the smallest frame where a launch's fixed cost is "
        "under 10%% of the fastest tracer's kernel time (default: each scene's golden size)",
    )
    p.add_argument(
        "--repeats", type=int, default=5, help="timed launches per cell (median and IQR reported)"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument(
        "--out",
        metavar="DIR",
        type=out_folder("--out"),
        help="write results.json, results.csv and pareto PNGs into this folder (new, or one sdfbench wrote)",
    )
    p.add_argument(
        "--baseline", metavar="OLD.json", help="show what changed against an earlier results.json"
    )
    p.add_argument(
        "--sweep",
        metavar="FILE.toml",
        help="a sweep file ({method = {param = [values]}}) instead of the preset",
    )
    p.add_argument("--device", help=DEVICE_HELP)
    p.add_argument("--gl-device", help=GL_DEVICE_HELP)
    p.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    from ..bench import sweep as bench

    scenes = [load_scene(p) for p in (args.scenes or bundled_scenes())]
    unique_scene_names(scenes)
    check_device(args.device)
    if args.repeats < 1:
        raise InputError("--repeats", "", "must be >= 1")
    old = (
        load_results(args.baseline, bench.check_results, "results.json of `sdfbench bench`")
        if args.baseline
        else None
    )
    sweep = bench.load_sweep(args.sweep) if args.sweep else None
    size = "auto" if args.size == "auto" else parse_size(args.size)
    data = bench.run_bench(
        scenes,
        quick=args.quick,
        size=size,
        repeats=args.repeats,
        progress=not args.json,
        sweep=sweep,
        device=args.device,
    )
    if args.out:
        with fileio.atomic_folder(args.out) as out:
            fileio.write_json(out / "results.json", data)
            fileio.write_text(out / "results.csv", bench.to_csv(data))
            for sc in scenes:
                fileio.write_bytes(
                    out / f"pareto_{fileio.unique_name(sc.name)}.png",
                    bench.pareto_png(data, sc.name),
                )
    if args.json:
        print(fileio.dumps(data))
    else:
        print(bench.format_results(data))
    if old is not None:
        changes = bench.baseline_diff(data, old)
        print(
            "\nchanges against the baseline beyond the noise:"
            if changes
            else "\nno change beyond the noise",
            file=sys.stderr if args.json else sys.stdout,
        )
        for line in changes:
            print("  " + line, file=sys.stderr if args.json else sys.stdout)
    return 0


def _report(sub):
    p = sub.add_parser(
        "report", help="self-contained HTML report (default: the bundled scenes, quick preset)"
    )
    p.add_argument("scenes", nargs="*", help="scene files (default: the bundled scenes)")
    p.add_argument(
        "--out",
        default=None,
        type=out_folder("--out"),
        help="report folder, new or one sdfbench wrote (default reports/latest)",
    )
    p.add_argument(
        "--from",
        dest="from_dir",
        metavar="DIR",
        help="read results.json / table.json from DIR instead of running",
    )
    p.add_argument("--device", help=DEVICE_HELP)
    p.add_argument("--gl-device", help=GL_DEVICE_HELP)
    p.add_argument("--shader-timeout", type=_seconds, metavar="S", help=SHADER_TIMEOUT_HELP)
    p.add_argument(
        "--width",
        type=image_width("--width"),
        default=320,
        metavar="W",
        help="width of the frames of the per-scene sections, pixels (the camera's if smaller; "
        "at a scene's golden width, 160, its shipped reference is used; other widths build "
        "and cache a certified reference)",
    )
    p.add_argument(
        "--jobs",
        type=job_count("--jobs"),
        metavar="N",
        help="processes for the untimed work (PoCL's first compiles, the stability cases), run "
        "before anything is timed (default: $SDFBENCH_JOBS, else the cores this process may use)",
    )
    p.set_defaults(func=cmd_report)


def cmd_report(args) -> int:
    from pathlib import Path

    from ..bench import sweep as bench
    from ..bench.stress import StressResult
    from ..bench.table import format_table
    from ..paths import default_report_dir
    from ..report.html import build_report, check_given

    out = Path(args.out) if args.out else fileio.check_folder_target(default_report_dir(), "--out")
    given = {}
    if args.from_dir:
        fileio.check_path_length(args.from_dir, "--from")
        src = fileio.check_input_folder(args.from_dir, "--from")
        for name, use, what in (
            ("results.json", bench.check_results, "results.json of `sdfbench bench`"),
            ("table.json", format_table, "table.json of `sdfbench table --json`"),
            ("stress.json", StressResult.from_json, "stress.json of `sdfbench stress --json`"),
        ):
            if (src / name).exists():
                given[name] = load_results(src / name, use, what)
        if not given:
            raise InputError(
                "--from", "", f"{args.from_dir} holds none of results.json, table.json, stress.json"
            )
        check_given(given, {name: src / name for name in given})
    scenes = [load_scene(p) for p in (args.scenes or bundled_scenes())]
    unique_scene_names(scenes)
    check_device(args.device)
    with fileio.atomic_folder(out) as tmp:
        # scenes the user names all get their speed section; the bundled set gets BENCH_SCENES'
        build_report(
            scenes,
            tmp,
            given=given,
            device=args.device,
            speed_scenes=scenes if args.scenes else None,
            width=args.width,
            jobs=args.jobs or default_jobs(),
        )
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"report: {out / 'index.html'} ({size / 1e6:.1f} MB)")
    return 0


def _stress(sub):
    p = sub.add_parser(
        "stress", help="the stability cases x methods, measured against closed forms"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument(
        "--jobs",
        type=job_count("--jobs"),
        metavar="N",
        help="processes the cases run in (none is timed; default: $SDFBENCH_JOBS, else the cores "
        "this process may use)",
    )
    # no --device flag, but the cases run kernels: the environment's device is checked first
    p.set_defaults(func=cmd_stress, device=None)


def cmd_stress(args) -> int:
    """The cases, their rows, then each declared expectation's outcome; exit 1 on a surprise (an
    expected break that did not happen, or an unexpected one), 0 otherwise."""
    from ..bench.stress import run_stress

    result = run_stress(progress=not args.json, jobs=args.jobs or default_jobs())
    print(fileio.dumps(result.to_json()) if args.json else result.table())
    return 1 if result.surprises else 0


def _glsl(sub):
    p = sub.add_parser(
        "glsl",
        help="a scene's distance bound as one self-contained GLSL function, map(vec3 p), to paste "
        "into a shader",
    )
    p.add_argument("scene", help="scene file (.toml) or a bundled scene's name")
    p.add_argument("--name", default="map", help="the function's name (default: map)")
    p.add_argument("--out", type=out_file("--out"), help="write it here (default: stdout)")
    p.set_defaults(func=cmd_glsl)


def cmd_glsl(args) -> int:
    from ..codegen.glsl import GLSLUnsupported, standalone_map

    if not args.name.isidentifier() or args.name.startswith(("gl_", "sdfb_")) or "__" in args.name:
        raise InputError("--name", "", f"{args.name!r} is not a GLSL function name of its own")
    scene = load_scene(args.scene)
    try:
        text = standalone_map(scene.shape, args.name)
    except GLSLUnsupported as e:
        raise InputError(
            scene.path, "shape", f"cannot be written as a standalone GLSL map: {e}"
        ) from None
    if args.out:
        fileio.write_text(args.out, text)
        print(f"{scene.name}: {args.name}(vec3 p) in GLSL -> {args.out}")
    else:
        print(text, end="")
    return 0


def _doctor(sub):
    p = sub.add_parser(
        "doctor",
        help="the optional system parts (libLLVM for Mitsuba, Oclgrind, Chromium, EGL and Mesa "
        "for GLSL): which are here, their versions, how to install the others",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=cmd_doctor)


def cmd_doctor(args) -> int:
    """One line a part; exit 0 whatever is missing (a missing part only leaves rows out)."""
    from .. import system

    if args.json:
        print(
            fileio.dumps(
                [
                    {
                        "part": s.key,
                        "title": s.part.title,
                        "present": s.present,
                        "version": s.version,
                        "detail": s.detail,
                        "install": s.part.install,
                    }
                    for s in system.statuses()
                ]
            )
        )
    else:
        print("\n".join(system.doctor_lines()))
    return 0


# The commands in the order of `sdfbench --help`: name -> the function that adds its parser.
COMMANDS = {
    "render": _render,
    "rays": _rays,
    "reference": _reference,
    "golden": _golden,
    "compare": _compare,
    "grid": _grid,
    "table": _table,
    "bench": _bench,
    "report": _report,
    "stress": _stress,
    "glsl": _glsl,
    "doctor": _doctor,
}
