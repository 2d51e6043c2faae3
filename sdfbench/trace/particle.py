"""The particle-based projection on the device (kernels/particle.cl): the flow from many points at
once, and the method's precomputed channels built with it (`sdfbench.scene.textures` holds the
texture, its numpy float64 flow and the channels' layout).

The channels are built in double where the device has it (the precompute is done once per scene,
so it is worth the precision), on the texture's ``res`` grid over the bounds, and cached per scene
and device in this process: every tracer of a scene reads the same channels.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..codegen.emit import emit_scene
from ..scene import sampling, textures
from ..scene.model import Scene
from . import runtime as clrt
from .programs import kernel_args, program_source

_CHANNELS: dict = {}
# host bytes a sample of the channels' grid takes while they are built (textures.flow_channels:
# the samples, f, the helper points, the channels and the masks); measured: 1.1 GB peak RSS at res
# 256 on textured-particle (8.5 million samples), some 0.3 GB of it the process itself
CHANNEL_BUILD_BYTES_PER_SAMPLE = 128


def device_flow(scene: Scene, pts: np.ndarray, rt: clrt.Runtime) -> tuple[np.ndarray, np.ndarray]:
    """The flow (`textures.particle_flow`'s steps) from each point (n, 3) to the scene texture's
    helper, on `rt` in double where it has it, else float.  Returns (q (n, 3) float64, fallback
    (n,) bool)."""
    import pyopencl as cl

    double = rt.has_double
    real = np.float64 if double else np.float32
    code = emit_scene(scene.shape, double=double)
    prg = rt.build(program_source(code, "particle.cl"), ("-D", "SDF_DOUBLE") if double else ())
    c, r = scene.texture.helper
    n = len(pts)
    q, fb = (
        rt.empty(3 * n * np.dtype(real).itemsize),
        rt.empty(n),
    )  # no points: the runtime runs nothing
    args = kernel_args(
        ("PARTICLE_ARGS",),
        {
            "P": rt.buffer(code.params.astype(real)),
            "pts": rt.buffer(np.asarray(pts, real).reshape(-1)),
            "n": n,
            "helper": rt.buffer(np.array([*c, r], real)),
            "h": textures.particle_grad_h(double, r),
            "q": q,
            "fallback": fb,
        },
        {},
        real,
    )
    rt.launch(cl.Kernel(prg, "particle_channels"), (n,), *args)
    q_host, fb_host = np.empty((n, 3), real), np.empty(n, np.uint8)
    cl.enqueue_copy(rt.queue, q_host, q)
    cl.enqueue_copy(rt.queue, fb_host, fb)
    rt.queue.finish()
    return q_host.astype(np.float64), fb_host.astype(bool)


def build_channels(scene: Scene, rt: clrt.Runtime, grid=None) -> textures.Channels:
    """`textures.flow_channels` of the scene's particle texture with the device flow, on `grid`
    or one of the texture's ``res``; refused before anything is allocated where it will not fit."""
    grid = grid or sampling.sampling_grid(np.asarray(scene.bounds), scene.texture.res)
    sampling.check_memory(
        grid.count * CHANNEL_BUILD_BYTES_PER_SAMPLE,
        f"a {'x'.join(map(str, grid.shape))} particle-texture channel grid",
        flag=f"{scene.path}: texture.res",
        fix="give the particle texture a lower res",
    )
    return textures.flow_channels(
        scene.texture, scene.f, grid, flow=lambda p: device_flow(scene, p, rt)
    )


def with_channels(scene: Scene, rt: clrt.Runtime) -> Scene:
    """The scene with its particle texture's channels built (cached per scene and device); any
    other scene as it is."""
    tex = scene.texture
    if tex is None or tex.type != "particle" or not tex.precompute or tex.channels is not None:
        return scene
    key = (scene.hash, rt.name)
    if key not in _CHANNELS:
        _CHANNELS[key] = build_channels(scene, rt)
    return replace(scene, texture=replace(tex, channels=_CHANNELS[key]))
