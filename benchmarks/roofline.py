"""The 16-lane kernels against their roofline: each kernel's time beside the larger of two bounds,
its frame's bytes over the device's copy bandwidth and its evaluations over the peak rate of its
own step, and the sphere tracer's step rate as a fraction of this device's peak sphere step.

    python benchmarks/roofline.py [--repeats 10]

- Peak: the best rate of ``benchmarks/peak.cl`` (the sphere step alone, every lane busy, no memory,
  1, 2, 4 or 8 independent chains a work-item: one chain measures a step's latency, not the core's
  throughput), against the sphere tracer's rays x mean steps / kernel time on the sphere at 1024^2.
- Memory bound: the bytes a launch must move (`frame_bytes`: the rays it reads, where it reads
  them, a grid once, its outputs) over the bandwidth of ``benchmarks/roofline.cl``'s copy kernel
  (64 MiB each way); the write bound takes the writes at its fill kernel's rate instead (a CPU
  reads each line it writes first).
- Compute bound: the march's evaluations (the frame's steps) plus, a hit, the normal's (one where
  the scene has an analytic gradient, `Node.has_gradient`, else six) over the peak rate of the
  kernel's own step (`step_peak`).  The grid tracer's probes and regula falsi evaluate the true f
  but are counted at the trilinear rate, so its compute bound is low by their share.

Kernel medians (IQR) from OpenCL profiling events, every kernel of a table interleaved
(`sdfbench.bench.timing.interleaved`).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench import paths
from sdfbench.bench.timing import interleaved
from sdfbench.codegen.emit import emit_scene
from sdfbench.trace import prepare
from sdfbench.trace import runtime as clrt
from sdfbench.trace.programs import ARGS, program_source
from sdfbench.trace.tracer import kernel_files

HERE = Path(__file__).resolve().parent
CASES = [
    ("sphere", (1024, 1024), "sphere", {"lanes": 16}),
    ("sphere", (1024, 1024), "segment", {"lanes": 16}),
    ("blobs", (640, 512), "sphere", {"lanes": 16}),
    ("blobs", (640, 512), "segment", {"lanes": 16}),
    ("blobs", (640, 512), "grid", {"lanes": 16, "res": 64, "iters": 10, "resumes": 4}),
]


def _event_measure(kernel, queue, global_size, local_size, *args):
    """The measure of one launch: its kernel ms from profiling events."""
    return lambda: clrt.event_ms(kernel(queue, global_size, local_size, *args))


def peak_rate(rt, repeats: int) -> list[float]:
    """M sphere steps/s of peak.cl with 1, 2, 4 and 8 chains a work-item (2M rays x 256 steps)."""
    import pyopencl as cl

    items, steps = 2 * 65536, 256
    out = rt.empty(items * 16 * 4)
    launches = [
        _event_measure(
            cl.Kernel(
                rt.build((HERE / "peak.cl").read_text(), ("-D", f"CHAINS={c}")), "sphere_steps"
            ),
            rt.queue,
            (items,),
            None,
            out,
            np.int32(steps),
        )
        for c in (1, 2, 4, 8)
    ]
    return [items * 16 * steps / t.median / 1e3 for t in interleaved(launches, repeats)]


_PROGRAMS: dict = {}


def roofline_program(rt, scene, chains: int):
    """The 16-lane program of `scene` (its generated code, then the packet tracers' files) with
    roofline.cl appended, CHAINS=`chains`: (program, its parameter buffer)."""
    key = (scene.hash, chains)
    if key not in _PROGRAMS:
        code = emit_scene(scene.shape, packet=16)
        src = program_source(code, *kernel_files(16)) + "\n" + (HERE / "roofline.cl").read_text()
        _PROGRAMS[key] = (
            rt.build(src, ("-D", "LANES=16", "-D", f"CHAINS={chains}")),
            rt.buffer(code.params.astype(np.float32)),
        )
    return _PROGRAMS[key]


def copy_bandwidth(rt, scene, repeats: int, mib: int = 64) -> tuple[float, float]:
    """(copy GB/s, fill GB/s): roofline.cl's copy kernel (bytes read + written over its kernel
    time, `mib` MiB each way: 64 is far past the caches) and its fill kernel (bytes written)."""
    import pyopencl as cl

    n = mib * 2**20 // 16
    a, b = rt.buffer(np.ones(n * 4, np.float32)), rt.empty(n * 16)
    prg = roofline_program(rt, scene, 1)[0]
    copy, fill = interleaved(
        [
            _event_measure(cl.Kernel(prg, "copy"), rt.queue, (n,), None, a, b),
            _event_measure(cl.Kernel(prg, "fill"), rt.queue, (n,), None, b),
        ],
        repeats,
    )
    return 2 * n * 16 / copy.median / 1e6, n * 16 / fill.median / 1e6


def common_args(trace) -> dict:
    """`trace`'s kernel arguments of the TRACE_ARGS group (every tracer's first), by name."""
    return dict(zip((a.name for a in ARGS["TRACE_ARGS"]), trace.args))


def step_peak(rt, trace, repeats: int, kind: str, steps: int = 256) -> float:
    """The peak rate (G steps/s) of a kernel's own step at `trace`'s scene and rays: roofline.cl's
    scene_steps (`kind` "scene": the scene's packet step) or grid_steps ("grid": the trilinear read
    of `trace`'s grid), every lane busy for `steps` steps, the best of 1, 2 and 4 chains."""
    import pyopencl as cl

    W, H = trace.size
    items = (W // 4, H // 4)  # one 4x4 tile a work-item
    out = rt.empty(items[0] * items[1] * 16 * 4)
    common = common_args(trace)
    launches = []
    for chains in (1, 2, 4):
        prg, pbuf = roofline_program(rt, trace.scene, chains)
        if kind == "scene":
            k = cl.Kernel(prg, "scene_steps")
            args = (pbuf, common["cam"], common["rays"], out, np.int32(steps))
        else:
            g = trace.grid
            k = cl.Kernel(prg, "grid_steps")
            args = (
                pbuf,
                common["cam"],
                common["rays"],
                trace.args[-1],
                *np.float32(g.origin),
                np.float32(g.spacing),
                *np.int32(g.distance.shape),
                out,
                np.int32(steps),
            )
        launches.append(_event_measure(k, rt.queue, items, rt.packet_local_size, *args))
    return max(
        items[0] * items[1] * 16 * steps / t.median / 1e6 for t in interleaved(launches, repeats)
    )


def frame_bytes(trace) -> tuple[int, int]:
    """(bytes read, bytes written) that a launch of `trace` must move at least: its ray buffer
    and a grid tracer's grid read once; its outputs written."""
    read = common_args(trace)["rays"].size + (trace.args[-1].size if trace.grid is not None else 0)
    return read, sum(b.size for b in trace.outputs.values())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    rt = clrt.runtime(None)
    scenes = {n: sdfbench.load(paths.bundled_scene(n)) for n in ("sphere", "blobs")}
    traces = [prepare(scenes[n], m, size=size, **kw) for n, size, m, kw in CASES]
    times = interleaved([lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces], a.repeats)
    frames = [t.run() for t in traces]
    rates = peak_rate(rt, a.repeats)
    fr, (W, H) = frames[0], CASES[0][1]
    ours = W * H * float(fr.steps[fr.steps > 0].mean()) / times[0].median / 1e3
    print(
        f"device: {rt.name}; medians (IQR) of {a.repeats} interleaved repeats\n\n"
        f"peak (peak.cl, 1 / 2 / 4 / 8 chains): {' / '.join(f'{r:.0f}' for r in rates)} M sphere "
        f"steps/s; the 16-lane sphere tracer on the sphere at {W}x{H}: {ours:.0f} M steps/s, "
        f"{ours / max(rates):.1%} of the peak"
    )
    bw, fill_bw = copy_bandwidth(rt, scenes["sphere"], a.repeats)
    print(f"copy bandwidth {bw:.1f} GB/s, fill {fill_bw:.1f} GB/s (roofline.cl, 64 MiB)\n")
    print(
        "| kernel | ms (IQR) | MB a frame (read + written) | memory bound ms (copy; write) | "
        "M evaluations | step peak G/s | compute bound ms | time / larger bound (copy; write) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    peaks = {}
    for (name, size, m, _kw), t, tr, fr in zip(CASES, times, traces, frames):
        normal_evals = int(fr.hit.sum()) * (1 if tr.scene.shape.has_gradient else 6)
        march = float(fr.steps.sum())
        if (name, "scene") not in peaks:
            peaks[name, "scene"] = step_peak(rt, tr, a.repeats, "scene")
        read, written = frame_bytes(tr)
        mem, mem_w = (read + written) / bw / 1e6, read / bw / 1e6 + written / fill_bw / 1e6
        if m == "grid":
            peaks[name, "grid"] = step_peak(rt, tr, a.repeats, "grid")
            comp = march / peaks[name, "grid"] / 1e6 + normal_evals / peaks[name, "scene"] / 1e6
            peak = f"{peaks[name, 'grid']:.2f} (trilinear), {peaks[name, 'scene']:.2f} (f)"
        else:
            comp = (march + normal_evals) / peaks[name, "scene"] / 1e6
            peak = f"{peaks[name, 'scene']:.2f}"
        print(
            f"| {name} {'x'.join(map(str, size))}, {m} x16 | {t.median:.2f} ({t.iqr:.2f}) | "
            f"{read / 1e6:.1f} + {written / 1e6:.1f} | {mem:.2f}; {mem_w:.2f} | "
            f"{(march + normal_evals) / 1e6:.2f} | {peak} | {comp:.2f} | "
            f"{t.median / max(mem, comp):.2f}x; {t.median / max(mem_w, comp):.2f}x |",
            flush=True,
        )


if __name__ == "__main__":
    main()
