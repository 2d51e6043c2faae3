"""The analytic OpenCL tracers (sphere, relaxed, linear): the method's kernel on the scene's
generated distance bound, behind `Trace`.  Which kernel and which arguments is the method table's
(`sdfbench.methods`)."""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from ..methods import Method
from ..scene import params as P
from ..scene.model import Scene
from . import runtime as clrt
from .particle import with_channels
from .programs import kernel_args, scene_program
from .tracer import Trace, check_precision, common_values, kernel_files, pixel_passes


def check_lanes(lanes: int, precision: str, method: Method) -> None:
    if lanes != 1 and precision != "float":
        raise InputError("--lanes", "", "the packet form runs in float only")
    if lanes != 1 and method.backend("opencl").packet_kernel is None:
        raise InputError("--lanes", "", f"method {method.name!r} has no packet form")


def check_landing(p: dict) -> None:
    if p.get("landing", "off") != "off" and p.get("lanes", 1) != 1:
        raise InputError("--landing", "", "landing runs in the scalar kernels only: use --lanes 1")


def prepare_analytic(
    scene: Scene, method: Method, *, size=None, device: str | None = None, **overrides
) -> Trace:
    p = P.resolve(method.name, scene.render, overrides)
    size = tuple(size or scene.camera.size)
    rt = clrt.runtime(device)
    lanes = p.get("lanes", 1)
    check_lanes(lanes, p["precision"], method)
    check_landing(p)
    check_precision(scene, p["precision"], method)
    scene = with_channels(scene, rt)  # a particle texture's precomputed channels (the method)
    t = time.perf_counter()
    prg, pbuf = scene_program(
        rt,
        scene,
        p["precision"],
        *kernel_files(lanes, scene),
        packet=lanes if lanes != 1 else 0,
        need=method.needs,
        normals=p.get("normals", "gradient"),
    )
    build_ms = (time.perf_counter() - t) * 1e3
    real = np.float64 if p["precision"] == "double" else np.float32
    values, out = common_values(rt, scene, p, size, real)
    values["P"] = pbuf
    import pyopencl as cl

    ocl = method.backend("opencl")
    kernel = cl.Kernel(
        prg, ocl.kernel if lanes == 1 else ocl.packet_kernel
    )  # fresh: its arguments are ours
    args = kernel_args(ocl.args, values, p, real)
    passes = pixel_passes(rt, prg, scene, method, p, values, out, size, real, lanes)
    return Trace(scene, method, p, rt, size, kernel, args, out, build_ms, lanes, passes=passes)
