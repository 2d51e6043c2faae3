"""The method table: one entry per method, the only place that knows what a method is.

The command line (``--method`` choices, which flags apply), the scene checker (``[render]``,
``[expect.M]``, ``[sweep]``), the tracers (which kernel, which arguments, which preparation), bench,
report, stress and Table 1 read it; nothing else branches on a method's name or a backend's.
Adding a method is adding an entry here (plus its kernel in ``trace/kernels`` if it is a new
tracer).

A tracer runs on one or more backends (`Backend`): ``opencl`` (pyopencl; every tracer) and
``glsl`` (compute shaders through the GL runtime, `sdfbench.gl`; sphere and grid).  The backend is
the parameter ``backend`` of the methods that have more than one: the same algorithm and
parameters, the same `Frame` out, judged the same way.

The table is plain data (a shared leaf: every stage may read it).  Parameters are named here and
defined (checker, default, flag) in `sdfbench.scene.params`; kernel argument groups are named here
and declared in `sdfbench.trace.programs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

_TRACE = ("eps", "eps_mode", "max_steps", "t_max", "precision", "shadow_offset", "shadow_rule")


@dataclass(frozen=True)
class Backend:
    """How a tracer runs on one API.

    Attributes
    ----------
    name : str
        ``"opencl"`` or ``"glsl"``.
    kernel, packet_kernel : str or None
        OpenCL: the kernel of the scalar form and of the packet form (``lanes`` 8 or 16; None: no
        packet form).
    args : tuple of str
        OpenCL: the argument groups of `kernel`'s signature, in order (`sdfbench.trace.programs.ARGS`).
    files : tuple of str
        OpenCL: kernel files its kernels need (after ``common.cl`` and the scene code); a scene's
        program holds every tracer's (`TRACER_FILES`).
    shadow_kernel : str or None
        OpenCL: the shadow pass of a lit scene (``kernels/shadow.cl``), marching by the method's
        rule; ``shadow_args`` its argument groups.  The packet forms trace shadow rays with their
        primary packet kernel instead where ``shadow_rays`` (kernel, argument groups) names the
        kernel that writes the rays (None: the scalar pass serves the packet form too).
    shader : str or None
        GLSL: the file under ``trace/kernels`` with the compute shader's ``main``.
    values : dict
        The parameters whose values it restricts: name -> the values it takes (GLSL: one ray an
        invocation, float32 only).  A parameter given another value is refused.
    lit : bool
        Whether it renders a lit scene's shadows, textures and shading (where not, the lit checks
        are "not judged").
    part : str or None
        The optional system part it needs (`sdfbench.system.PARTS`).
    needs : str or None
        What the scene must support on this backend, where it differs from the method's
        (`Method.needs`): GLSL's analytic tracers need ``glsl``.
    """

    name: str
    kernel: str | None = None
    packet_kernel: str | None = None
    args: tuple = ("TRACE_ARGS",)
    files: tuple = ("trace.cl",)
    shadow_kernel: str | None = None
    shadow_args: tuple = ("SHADOW_ARGS",)
    shadow_rays: tuple | None = ("shadow_rays", ("SHADOW_ARGS", "SHADOW_RAYS_ARGS"))
    shader: str | None = None
    values: dict = field(default_factory=dict)
    lit: bool = True
    part: str | None = None
    needs: str | None = None


def _glsl(shader: str, needs: str | None = None) -> Backend:
    """A GLSL backend: the shader, one ray an invocation in float32, geometry only."""
    return Backend(
        "glsl",
        args=(),
        files=(),
        shader=shader,
        lit=False,
        part="gl",
        needs=needs,
        values={"lanes": (1,), "precision": ("float",)},
    )


@dataclass(frozen=True)
class Method:
    """One way of rendering a scene.

    Attributes
    ----------
    name : str
    doc : str
        One line for ``--help`` and the report.
    params : tuple of str
        The parameters it accepts (keys of `sdfbench.scene.params.PARAMS`), ``backend`` among
        them where it has more than one backend.
    backends : dict of str to Backend
        The APIs a tracer runs on, the default (``opencl``) first; empty for the peers.
    needs : str
        What the scene must support (`sdfbench.scene.nodes.Node.SUPPORTS`).
    preparation : str or None
        ``"grid"``: a distance grid is built before tracing (its time is reported apart).
    tracer : bool
        False for the peers (bench measures them as methods; they never render a tracer frame).
    peer : str or None
        What a peer is, read wherever peers appear (bench, verdict, tessellation, Table 1):
        ``"embree"`` (Embree on the marching-cubes mesh), ``"mitsuba"`` (Mitsuba 3's sdfgrid).
    part : str or None
        The optional system part it needs (`sdfbench.system.PARTS`), e.g. ``"mitsuba"``.
    records : tuple of str
        What it adds to ``meta["timings"]`` beyond kernel, build and host time.
    small : dict
        Parameters for small frames (stress cases, tests): what keeps it cheap but meaningful.
    """

    name: str
    doc: str
    params: tuple
    backends: dict = field(default_factory=dict)
    needs: str = "analytic"
    preparation: str | None = None
    tracer: bool = True
    records: tuple = ()
    small: dict = field(default_factory=dict)
    peer: str | None = (
        None  # a method that is not ours: "embree" (the mesh path), "mitsuba" (trace/mitsuba.py)
    )
    part: str | None = None  # the optional system part it needs (`sdfbench.system.PARTS`)
    requires: tuple = ()  # parameters without a default that a run must be given (a user's file)

    def needs_on(self, backend: str | None) -> str:
        """What the scene must support for this method on `backend`."""
        b = self.backends.get(backend or "opencl")
        return (b.needs if b is not None and b.needs else None) or self.needs

    def backend(self, name: str = "opencl") -> Backend:
        """The `Backend` of `name`; KeyError names the method's."""
        try:
            return self.backends[name]
        except KeyError:
            raise KeyError(
                f"method {self.name!r} has no {name!r} backend "
                f"(it has: {', '.join(self.backends) or 'none'})"
            ) from None


def _backends(*bs: Backend) -> dict:
    return {b.name: b for b in bs}


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "sphere",
            "sphere tracing on the distance bound (Hart 1996)",
            _TRACE + ("landing", "lanes", "normals", "backend"),
            backends=_backends(
                Backend(
                    "opencl",
                    kernel="trace_sphere",
                    packet_kernel="trace_sphere_packet",
                    args=("TRACE_ARGS", "LAND_ARGS"),
                    shadow_kernel="shadow_sphere",
                ),
                _glsl("sphere.glsl", needs="glsl"),
            ),
        ),
        Method(
            "relaxed",
            "over-relaxed sphere tracing (Keinert et al. 2014; Balint and Valasek 2018)",
            _TRACE + ("omega", "relax_rule", "landing"),
            backends=_backends(
                Backend(
                    "opencl",
                    kernel="trace_relaxed",
                    args=("TRACE_ARGS", "RELAXED_ARGS", "LAND_ARGS"),
                    shadow_kernel="shadow_sphere",
                ),  # the step rule changes a shadow ray's cost
            ),
        ),
        Method(
            "segment",
            "segment tracing on Lipschitz bounds over the segment ahead (Galin et al. 2020)",
            _TRACE + ("kappa", "seg_bound", "lanes"),
            backends=_backends(
                Backend(
                    "opencl",
                    kernel="trace_segment",
                    packet_kernel="trace_segment_packet",
                    args=("TRACE_ARGS", "SEGMENT_ARGS"),
                    shadow_kernel="shadow_segment",
                    shadow_args=("SHADOW_ARGS", "SEGMENT_ARGS"),
                ),
            ),
        ),
        Method(
            "linear",
            "fixed steps on the sign of f, then Illinois regula falsi",
            ("dt", "max_steps", "t_max", "refine_iters", "eps", "precision"),
            backends=_backends(
                Backend(
                    "opencl",
                    kernel="trace_linear",
                    args=("TRACE_ARGS", "LINEAR_ARGS"),
                    shadow_kernel="shadow_linear",
                    shadow_args=("SHADOW_ARGS", "LINEAR_ARGS"),
                ),
            ),
        ),
        Method(
            "grid",
            "the method's distance grid: Danielsson transform, fixed iterations, regula falsi",
            (
                "res",
                "iters",
                "sampler",
                "correction",
                "delta",
                "grid_eps",
                "resumes",
                "transform",
                "refine_iters",
                "eps",
                "t_max",
                "precision",
                "lanes",
                "shadow_resumes",
                "normals",
                "backend",
            ),
            backends=_backends(
                Backend(
                    "opencl",
                    kernel="trace_grid_buffer",
                    packet_kernel="trace_grid_packet",
                    args=("GRID_ARGS", "GRID_BUFFER"),
                    files=("trace.cl", "grid.cl"),
                    # its packet form keeps the scalar shadow pass: the packet kernel on shadow
                    # rays left more of them undecided on the plate (benchmarks: shadow rays)
                    shadow_kernel="shadow_grid_buffer",
                    shadow_args=("SHADOW_ARGS", "GRID_PARAMS", "GRID_BUFFER", "GRID_SHADOW"),
                    shadow_rays=None,
                ),
                _glsl("grid.glsl"),
            ),
            needs="grid",
            preparation="grid",
            records=("preprocess_ms", "upload_ms"),
            small={"res": 32, "iters": 20},
        ),
        Method(
            "shader",
            "a user's own GLSL raymarcher (--shader FILE) over the scene's rays, the scene's map in scope",
            ("shader", "t_max"),
            requires=("shader",),
            backends=_backends(
                Backend(
                    "glsl",
                    args=(),
                    files=(),
                    shader="shader.glsl",
                    lit=False,
                    part="gl",
                    needs="glsl",
                ),
            ),
            needs="glsl",
        ),
        Method(
            "mesh",
            "marching cubes + Embree (the reference, measured as a method)",
            ("res",),
            tracer=False,
            needs="numpy",
            peer="embree",
        ),
        Method(
            "mitsuba",
            "Mitsuba 3's sdfgrid on a grid of the scene (Dr.Jit LLVM, in a worker process; a peer)",
            ("res", "mitsuba_field"),
            tracer=False,
            needs="numpy",
            peer="mitsuba",
            part="mitsuba",
        ),
    )
}

PEERS = tuple(name for name, m in METHODS.items() if m.peer)
# the kernel files of every tracer, in order: one program of a scene holds them all
# (`sdfbench.trace.tracer.kernel_files`)
TRACER_FILES = tuple(
    dict.fromkeys(f for m in METHODS.values() for b in m.backends.values() for f in b.files)
)
BACKENDS = tuple(dict.fromkeys(b for m in METHODS.values() for b in m.backends))

TRACERS = tuple(name for name, m in METHODS.items() if m.tracer)


def available(name: str, backend: str | None = None) -> bool:
    """Whether method `name` (on `backend`, where given) can run on this machine: the optional
    system part it needs, if any, is here (`sdfbench.system`; a command leaves the others out
    with one line)."""
    m = get(name)
    part = m.part or (m.backend(backend).part if backend else None)
    if part is None:
        return True
    from .system import status

    return status(part).present


def not_applicable(name: str, params: dict) -> tuple[str, str] | None:
    """(parameter, why) where the parameters `params` do not apply to method `name` on their
    backend (a value the backend does not take), or None where they do."""
    m = get(name)
    b = params.get("backend") or next(iter(m.backends), None)
    if m.backends and b not in m.backends:
        return "backend", f"method {name!r} has no {b!r} backend (it has: {', '.join(m.backends)})"
    for k, allowed in (m.backends[b].values if m.backends else {}).items():
        if k in params and params[k] not in allowed:
            takes = " or ".join(map(str, allowed))
            return k, f"the {b} backend of {name} takes {k} {takes} only, not {params[k]!r}"
    return None


def label(name: str, backend: str | None) -> str:
    """A (method, backend) column's name: the method on its default backend (``sphere``), else
    the method and the backend (``sphere (glsl)``)."""
    m = get(name)
    if backend is None or not m.backends or backend == next(iter(m.backends)):
        return name
    return f"{name} ({backend})"


def variants(name: str) -> list[tuple[str, str | None]]:
    """(method, backend) of every column a method has in the matrix and Table 1: one a backend
    for a tracer, (name, None) for a peer."""
    m = get(name)
    return [(name, b) for b in m.backends] or [(name, None)]


def get(name: str) -> Method:
    """The entry of `name`; KeyError names the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r} (known: {', '.join(METHODS)})") from None
