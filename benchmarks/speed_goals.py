"""The speed goals of the methods work (issues 16 and 27), each a median of interleaved repeats
with its IQR, peers in the same process on the same rays:

1. sphere scene 1024x1024: the 16-lane sphere tracer (and segment) against Embree on the 256^3
   marching-cubes mesh, on the cores the process may use (`Caster`'s default);
2. blobs 640x512: the grid tracer (16 lanes) against Embree on the 256^3 mesh, with its hit mask's
   mismatch against the analytic one (segment tracing with a budget no ray exhausts): issue 27's
   step is 3x within 0.5% (5x stays the goal);
3. Danielsson's transform (distance.cl kernel time, and the call's wall time) against `edt` (two
   threads, wall time) at 128^3 and 256^3;
4. the fraction of this CPU's peak that the sphere tracer reaches: the best step rate of
   benchmarks/peak.cl (the sphere step alone, every lane busy, no memory, 1 to 8 independent
   chains in flight) against the tracer's (rays x mean steps / kernel time);
5. the roofline of each 16-lane kernel (`goal_roofline`): its frame's bytes over the device's
   copy bandwidth, and its evaluations over the peak rate of its own step, each kernel's time
   beside the larger of the two bounds.

    python benchmarks/speed_goals.py [--repeats 12] [--only sphere|blobs|danielsson|roofline]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench.bench.sweep import _cast_ms, _frame_rays
from sdfbench.scene import sampling
from sdfbench.trace import distance, prepare, render
from sdfbench.trace import runtime as clrt
from sdfbench.truth.reference import Caster, build_mesh

HERE = Path(__file__).resolve().parent
MESH_RES = 256


def stats(v):
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return float(med), float(q3 - q1)


def interleaved(fns, repeats):
    """Each function once as warm-up, then all of them in turn `repeats` times, the order rotated
    by one each round so that none always runs right after the same one (Embree leaves two busy
    threads and cold caches behind it): (median, IQR) each."""
    for f in fns:
        f()
    n = len(fns)
    runs = [[None] * n for _ in range(repeats)]
    for r in range(repeats):
        for j in [(k + r) % n for k in range(n)]:
            runs[r][j] = fns[j]()
    return [stats(col) for col in zip(*runs)]


def row(name, ms, iqr, peer_ms, peer_iqr, goal, extra=""):
    ratio = peer_ms / ms
    print(
        f"| {name} | {ms:.2f} ({iqr:.2f}) | {peer_ms:.2f} ({peer_iqr:.2f}) | {ratio:.2f}x | {goal} | "
        f"{'met' if ratio >= float(goal.split('x')[0].lstrip('>= ')) else 'not met'} | {extra} |"
    )


def tracer_vs_embree(scene, size, configs, repeats):
    caster = Caster(build_mesh(scene, MESH_RES))
    rays = _frame_rays(scene, size)
    traces = [prepare(scene, m, size=size, **kw) for m, kw in configs]
    fns = [lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces] + [
        lambda: _cast_ms(caster, *rays)
    ]
    return interleaved(fns, repeats), traces


def goal_sphere(repeats):
    sc = sdfbench.load(HERE.parent / "scenes" / "sphere.toml")
    size = (1024, 1024)
    configs = [("sphere", {"lanes": 16}), ("segment", {"lanes": 16})]
    res, traces = tracer_vs_embree(sc, size, configs, repeats)
    e_ms, e_iqr = res[-1]
    steps = []
    for (m, _kw), (ms, iqr), t in zip(configs, res, traces):
        fr = t.run()
        s = float(fr.steps[fr.steps > 0].mean())
        steps.append((ms, s))
        row(
            f"sphere 1024x1024, {m} x16",
            ms,
            iqr,
            e_ms,
            e_iqr,
            ">= 12x Embree",
            f"{size[0] * size[1] / ms / 1e3:.0f} Mrays/s, {s:.1f} steps/ray",
        )
    return size[0] * size[1], steps[0]


def goal_blobs(repeats):
    sc = sdfbench.load(HERE.parent / "scenes" / "blobs.toml")
    size = (640, 512)
    truth = render(sc, "segment", size=size, max_steps=50_000)
    configs = [
        ("grid", {"lanes": 16, "res": r, "iters": i, "resumes": k})
        for r, i, k in ((64, 10, 4), (64, 20, 4), (128, 10, 4), (128, 20, 4))
    ]
    res, traces = tracer_vs_embree(sc, size, configs, repeats)
    e_ms, e_iqr = res[-1]
    for (_m, kw), (ms, iqr), t in zip(configs, res, traces):
        fr = t.run()
        mask = float((fr.hit != truth.hit).mean())
        prep = t.prep.get("preprocess_ms", 0.0)
        row(
            f"blobs 640x512, grid res {kw['res']} iters {kw['iters']} resumes {kw['resumes']} x16",
            ms,
            iqr,
            e_ms,
            e_iqr,
            ">= 3x Embree",
            f"mask {mask:.3%} {'<=' if mask <= 0.005 else '>'} 0.5%; 5x the goal; "
            f"grid build {prep:.0f} ms",
        )


def goal_danielsson(repeats):
    sc = sdfbench.load(HERE.parent / "scenes" / "blobs.toml")
    rt = clrt.runtime(None)
    for res in (128, 256):
        grid = sampling.sampling_grid(sc.bounds, res, cube=True)
        inside = distance.sample_on_device(sc, grid, rt) < 0
        walls = []

        def ours(
            inside=inside, grid=grid, walls=walls
        ):  # kernel ms (the passes' events); its wall ms kept beside
            t = time.perf_counter()
            ms = distance.vector_transform(inside, grid.h, rt)[1]
            walls.append((time.perf_counter() - t) * 1e3)
            return ms

        def peer(inside=inside, grid=grid):
            t = time.perf_counter()
            distance.edt_signed(inside, grid.h, threads=2)
            return (time.perf_counter() - t) * 1e3

        (ms, iqr), (p_ms, p_iqr) = interleaved([ours, peer], max(repeats // 2, 5))
        name = f"Danielsson {'x'.join(map(str, grid.shape))}"
        row(
            name,
            ms,
            iqr,
            p_ms,
            p_iqr,
            ">= 1.5x edt",
            "kernel time (sum of the passes' events) against edt's wall time, 2 threads",
        )
        w_ms, w_iqr = stats(walls[1:])
        row(
            f"{name}, wall",
            w_ms,
            w_iqr,
            p_ms,
            p_iqr,
            ">= 1.5x edt",
            "wall time of the call (occupancy upload, launches from Python, result copy) against edt's",
        )


def goal_peak(n_rays, sphere, repeats):
    """The peak: the best rate of peak.cl over 1, 2, 4 and 8 independent chains per work-item (one
    chain measures a step's latency, not the core's throughput)."""
    import pyopencl as cl

    rt = clrt.runtime(None)
    items, steps = 2 * 65536, 256  # 2M rays x 256 steps
    out = rt.empty(items * 16 * 4)
    launches = []
    for chains in (1, 2, 4, 8):
        k = cl.Kernel(
            rt.build((HERE / "peak.cl").read_text(), ("-D", f"CHAINS={chains}")), "sphere_steps"
        )
        launches.append(
            lambda k=k: clrt.event_ms(k(rt.queue, (items,), None, out, np.int32(steps)))
        )
    rates = [
        (items * 16 * steps / ms / 1e3, ms, iqr) for ms, iqr in interleaved(launches, repeats)
    ]  # M steps/s
    peak_steps, ms, iqr = max(rates)
    t_ms, t_steps = sphere
    ours = n_rays * t_steps / t_ms / 1e3
    print(
        f"\npeak (benchmarks/peak.cl, 1 / 2 / 4 / 8 chains): {' / '.join(f'{r:.0f}' for r, _, _ in rates)} M sphere steps/s; "
        f"peak {peak_steps:.0f} ({peak_steps * 13 / 1e3:.0f} GFLOP/s at 13 per step), median {ms:.1f} ms (IQR {iqr:.1f}); "
        f"the 16-lane sphere tracer on the sphere scene: {ours:.0f} M steps/s, {ours / peak_steps:.1%} of the peak"
    )


_PEAK_PROGRAMS: dict = {}


def _peak_program(rt, scene, chains):
    """The 16-lane grid tracer's program of `scene` (its generated code, then trace.cl, grid.cl and
    packet.cl) with benchmarks/roofline.cl appended, CHAINS=`chains`: (program, its parameter buffer)."""
    from sdfbench.codegen.emit import emit_scene
    from sdfbench.trace.programs import program_source
    from sdfbench.trace.tracer import kernel_files

    key = (scene.hash, chains)
    if key not in _PEAK_PROGRAMS:
        code = emit_scene(scene.shape, packet=16)
        src = program_source(code, *kernel_files(16)) + "\n" + (HERE / "roofline.cl").read_text()
        _PEAK_PROGRAMS[key] = (
            rt.build(src, ("-D", "LANES=16", "-D", f"CHAINS={chains}")),
            rt.buffer(code.params.astype(np.float32)),
        )
    return _PEAK_PROGRAMS[key]


def copy_bandwidth(rt, scene, repeats, mib=64):
    """(copy GB/s, fill GB/s, copy ms, fill ms) of roofline.cl's copy kernel (bytes read + bytes
    written over its kernel time, `mib` MiB each way: 64 is about the 1024^2 frame's 61 bytes a
    pixel, far past the caches) and of its fill kernel (bytes written, `mib` MiB), medians."""
    import pyopencl as cl

    n = mib * 2**20 // 16
    a, b = rt.buffer(np.ones(n * 4, np.float32)), rt.empty(n * 16)
    prg = _peak_program(rt, scene, 1)[0]
    copy, fill = cl.Kernel(prg, "copy"), cl.Kernel(prg, "fill")
    (c_ms, _), (f_ms, _) = interleaved(
        [
            lambda: clrt.event_ms(copy(rt.queue, (n,), None, a, b)),
            lambda: clrt.event_ms(fill(rt.queue, (n,), None, b)),
        ],
        repeats,
    )
    return 2 * n * 16 / c_ms / 1e6, n * 16 / f_ms / 1e6, c_ms, f_ms


def _common_args(trace) -> dict:
    """`trace`'s kernel arguments of the TRACE_ARGS group (every tracer's first), by name."""
    from sdfbench.trace.programs import ARGS

    return dict(zip((a.name for a in ARGS["TRACE_ARGS"]), trace.args))


def step_peak(rt, trace, repeats, kind, steps=256):
    """The peak rate (G steps/s) of a kernel's own step at `trace`'s scene and rays: roofline.cl's
    scene_steps (`kind` "scene": the scene's packet step) or grid_steps ("grid": the trilinear read
    of `trace`'s grid), every lane busy for `steps` steps, the best of 1, 2 and 4 chains a work-item."""
    import pyopencl as cl

    W, H = trace.size
    items = (W // 4, H // 4)  # one 4x4 tile a work-item
    out = rt.empty(items[0] * items[1] * 16 * 4)
    common = _common_args(trace)
    launches = []
    for chains in (1, 2, 4):
        prg, pbuf = _peak_program(rt, trace.scene, chains)
        if kind == "scene":
            k = cl.Kernel(prg, "scene_steps")
            args = (pbuf, common["cam"], common["rays"], out, np.int32(steps))
        else:
            g = trace.grid
            nx, ny, nz = g.distance.shape
            k = cl.Kernel(prg, "grid_steps")
            args = (
                pbuf,
                common["cam"],
                common["rays"],
                trace.args[-1],
                *np.float32(g.origin),
                np.float32(g.spacing),
                np.int32(nx),
                np.int32(ny),
                np.int32(nz),
                out,
                np.int32(steps),
            )
        launches.append(
            lambda k=k, args=args: clrt.event_ms(k(rt.queue, items, rt.packet_local_size, *args))
        )
    return max(
        items[0] * items[1] * 16 * steps / ms / 1e6 for ms, _ in interleaved(launches, repeats)
    )


def frame_bytes(trace) -> tuple[int, int]:
    """(bytes read, bytes written) that a launch of `trace` must move at least: its ray buffer
    and a grid tracer's grid read once; its outputs written."""
    read = _common_args(trace)["rays"].size + (trace.args[-1].size if trace.grid is not None else 0)
    return read, sum(b.size for b in trace.outputs.values())


def goal_roofline(repeats):
    """Each 16-lane kernel's time beside its two bounds: its frame's bytes (`frame_bytes`) over the
    copy bandwidth (and, as the write bound, its reads at the copy bandwidth and its writes at the
    fill bandwidth: a CPU reads each line it writes first), and its evaluations over its own step's peak (`step_peak`): the march's
    evaluations (the frame's steps) plus, a hit, the normal's: one where the scene has an analytic
    gradient (`Node.has_gradient`, counted as one f), else six.  The grid tracer's steps are
    trilinear reads but for its probes and regula falsi (true f, counted at the trilinear rate: its
    compute bound is low by their share); its normals are true f, at the scene step's peak."""
    rt = clrt.runtime(None)
    scenes = {n: sdfbench.load(HERE.parent / "scenes" / f"{n}.toml") for n in ("sphere", "blobs")}
    cases = [
        ("sphere", (1024, 1024), "sphere", {"lanes": 16}),
        ("sphere", (1024, 1024), "segment", {"lanes": 16}),
        ("blobs", (640, 512), "sphere", {"lanes": 16}),
        ("blobs", (640, 512), "segment", {"lanes": 16}),
        ("blobs", (640, 512), "grid", {"lanes": 16, "res": 64, "iters": 10, "resumes": 4}),
    ]
    traces = [prepare(scenes[n], m, size=size, **kw) for n, size, m, kw in cases]
    times = interleaved([lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces], repeats)
    bw, fill_bw, bw_ms, fill_ms = copy_bandwidth(rt, scenes["sphere"], repeats)
    print(
        f"\nroofline: copy bandwidth {bw:.1f} GB/s (roofline.cl's copy, 64 MiB each way, {bw_ms:.2f} ms), "
        f"fill {fill_bw:.1f} GB/s (64 MiB written, {fill_ms:.2f} ms); "
        "step peaks: roofline.cl, every lane busy, best of 1/2/4 chains\n"
    )
    print(
        "| kernel | ms (IQR) | MB a frame (read + written) | memory bound ms (copy; write bound) | M evaluations | "
        "step peak G/s | compute bound ms | time / larger bound (copy; write) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    peaks = {}
    for (name, size, m, _kw), (ms, iqr), t in zip(cases, times, traces):
        fr = t.run()
        normal_evals = int(fr.hit.sum()) * (1 if t.scene.shape.has_gradient else 6)
        march = float(fr.steps.sum())
        if (name, "scene") not in peaks:
            peaks[name, "scene"] = step_peak(rt, t, repeats, "scene")
        read, written = frame_bytes(t)
        mem, mem_w = (read + written) / bw / 1e6, read / bw / 1e6 + written / fill_bw / 1e6
        if m == "grid":
            peaks[name, "grid"] = step_peak(rt, t, repeats, "grid")
            comp = march / peaks[name, "grid"] / 1e6 + normal_evals / peaks[name, "scene"] / 1e6
            peak = f"{peaks[name, 'grid']:.2f} (trilinear), {peaks[name, 'scene']:.2f} (f)"
        else:
            comp = (march + normal_evals) / peaks[name, "scene"] / 1e6
            peak = f"{peaks[name, 'scene']:.2f}"
        print(
            f"| {name} {'x'.join(map(str, size))}, {m} x16 | {ms:.2f} ({iqr:.2f}) | {read / 1e6:.1f} + {written / 1e6:.1f} | "
            f"{mem:.2f}; {mem_w:.2f} | {(march + normal_evals) / 1e6:.2f} | {peak} | {comp:.2f} | "
            f"{ms / max(mem, comp):.2f}x; {ms / max(mem_w, comp):.2f}x |"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=12)
    ap.add_argument(
        "--only",
        choices=("sphere", "blobs", "danielsson", "roofline"),
        help="one goal (the peak comes with sphere)",
    )
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    rt = clrt.runtime(None)
    print(
        f"device: {rt.name}; Embree: embreex, 2 threads, {MESH_RES}^3 mesh; medians (IQR) of {a.repeats} interleaved repeats\n"
    )
    print("| goal | ours ms (IQR) | peer ms (IQR) | peer / ours | goal | | notes |")
    print("|---|---|---|---|---|---|---|")
    if a.only in (None, "sphere"):
        n, sphere = goal_sphere(a.repeats)
    if a.only in (None, "blobs"):
        goal_blobs(a.repeats)
    if a.only in (None, "danielsson"):
        goal_danielsson(a.repeats)
    if a.only in (None, "sphere"):
        goal_peak(n, sphere, a.repeats)
    if a.only in (None, "roofline"):
        goal_roofline(a.repeats)


if __name__ == "__main__":
    main()
