"""Load and validate scene files (TOML, data only, never executed) into a `Scene`.

Every rule has its own message naming the file and the key path (`InputError`); validation is
complete before anything is rendered or written.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import fileio, tolerances
from .. import metric_keys as metrics_keys
from ..errors import InputError
from ..methods import METHODS
from . import lighting, nodes, params, textures
from . import schema as S
from .camera import Camera
from .schema import Field

MAX_DEPTH = 64  # nesting of shape tables
# Nodes in one tree (blob centres are data, not nodes).  Every node is inlined into the kernels, and
# the build time grows with them, the 16-lane program's fastest: 512 keeps its build under half a
# minute on two cores (`python benchmarks/limits.py nodes 64 128 256 512` measures it).
MAX_NODES = 512
from ..fileio import MAX_PIXELS, MAX_SIDE  # noqa: E402 (the limits live with the other input rules)

# Derived bounds (a node's size plus its offset) may reach a few times schema.NUMBER_LIMIT; three
# squares of 4e18 stay well inside float32's 3.4e38.
COORD_LIMIT = 4 * S.NUMBER_LIMIT
UP_PARALLEL_SINE = 1e-6  # |fwd x up| below this: up is parallel to the view (right is undefined)

FORMAT_KEYS = (
    "name",
    "description",
    "camera",
    "render",
    "shape",
    "bounds",
    "light",
    "material",
    "texture",
    "expect",
    "sweep",
)


@dataclass(frozen=True)
class Scene:
    """A validated scene.

    Attributes
    ----------
    bounds : (2, 3) float64
        Box that holds the solid: rays are clipped to it, grids sample it (padded).
    """

    name: str
    description: str
    path: str
    camera: Camera
    render: dict
    shape: nodes.Node
    bounds: np.ndarray
    bounds_given: bool
    expect: dict = field(default_factory=dict)
    sweep: dict = field(default_factory=dict)
    base_dir: str = "."
    lights: tuple = ()  # lighting.Light: shading (`color`) only where there are some
    material: lighting.Material | None = None
    texture: textures.Texture | None = None  # modulates the diffuse colour of a lit scene

    @cached_property
    def hash(self) -> str:
        """Content hash of everything that changes what is rendered (not expect/sweep/description)."""
        data = {
            "shape": self.shape.to_data(),
            "camera": self.camera.__dict__,
            "bounds": self.bounds.tolist(),
            "render": self.render,
            **lighting.to_data(self.lights, self.material),  # nothing for a scene without lights
            **({"texture": self.texture.to_data()} if self.texture else {}),
        }
        return hashlib.sha256(fileio.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    @property
    def textured(self) -> bool:
        """A [texture], or a node's own: the frames get a texture pass."""
        return self.texture is not None or self.shape.textured

    @property
    def supports(self) -> frozenset:
        return nodes.supports(self.shape)

    @property
    def smallest_feature(self) -> float:
        """The smallest length a primitive of the scene is made of (`Node.feature_sizes`)."""
        return self.shape.smallest_feature()

    @property
    def user_maps(self) -> tuple:
        """The scene's users' GLSL maps (`nodes.GLSLMap`)."""
        return tuple(n for n in self.shape.walk() if isinstance(n, nodes.GLSLMap))

    @property
    def parts(self) -> tuple[str, ...]:
        """The optional system parts (`sdfbench.system.PARTS` keys) the scene's f needs: GL for a
        GLSL map (every method, the truth too, samples f on GL)."""
        return ("gl",) if self.user_maps else ()

    @cached_property
    def opencl_shape(self) -> nodes.Node:
        """The tree OpenCL programs are made of: the scene's own, or where it holds a GLSL map
        (which OpenCL cannot run) the scene's f sampled in float64 over its bounds at
        `OPENCL_SAMPLES_RES` and read back trilinearly, as a mesh node's distance is."""
        if not self.user_maps:
            return self.shape
        from .sampling import sample, sampling_grid

        g = sampling_grid(self.bounds, OPENCL_SAMPLES_RES)
        vals = sample(self.f, g, block_bytes=64 << 20)
        return nodes.SampledField(vals, g.origin, g.h, self.shape.lipschitz)

    @property
    def unsafe(self) -> bool:
        """True when a node carries unsafe_bound_scale != 1 (every report says so)."""
        return any(n.unsafe_bound_scale != 1 for n in self.shape.walk())

    def f(self, p: np.ndarray) -> np.ndarray:
        """The implicit function f at points p (..., 3) float64 (numpy evaluator)."""
        from .evaluate import NumpyMath

        p = np.asarray(p, float)
        return self.shape.fd(NumpyMath, p[..., 0], p[..., 1], p[..., 2])[0]

    def fd(self, p: np.ndarray):
        """(f, d) at points p (..., 3): the function and its safe distance bound."""
        from .evaluate import NumpyMath

        p = np.asarray(p, float)
        return self.shape.fd(NumpyMath, p[..., 0], p[..., 1], p[..., 2])


# samples along the longest axis of the f that OpenCL reads of a scene with a GLSL map
OPENCL_SAMPLES_RES = 128


# ----------------------------------------------------------------------------------- loading
def resolve(path: str | Path) -> Path:
    """A scene argument as a path: the file itself, or for a bare name with no such file (``sphere``)
    the bundled scene of that name, from any folder."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and len(p.parts) == 1:
        from .. import paths

        bundled = paths.bundled_scene(p.name)
        if bundled.is_file():
            return bundled
    return p


def load(path: str | Path) -> Scene:
    """Read and validate a scene file (or a bundled scene by name: `resolve`); raises `InputError`
    naming the file and key on any fault."""
    path = resolve(path)
    raw = S.read_toml(path, "scene file")
    return from_dict(raw, source=str(path), stem=path.stem, base_dir=str(path.parent))


def from_dict(
    raw: dict, *, source: str = "<scene>", stem: str = "scene", base_dir: str = "."
) -> Scene:
    src = source
    for k in raw:
        if k not in FORMAT_KEYS:
            raise InputError(src, k, f"unknown key (known: {', '.join(FORMAT_KEYS)})")
    name = S.string(raw.get("name", stem), "name", src)
    if not name.strip():
        raise InputError(src, "name", "must not be empty")
    description = S.string(raw.get("description", ""), "description", src)

    if "camera" not in raw:
        raise InputError(src, "camera", "required table is missing")
    camera = _camera(S.table(raw["camera"], "camera", src), src)
    render = params.check_params(raw.get("render", {}), None, "render", src)

    if "shape" not in raw:
        raise InputError(src, "shape", "required table is missing")
    counter = [0]
    lights = lighting.load_lights(raw.get("light"), src)
    shape = _node(
        S.table(raw["shape"], "shape", src), "shape", src, 0, counter, Path(base_dir), lights
    )

    bounds_given = "bounds" in raw
    if bounds_given:
        b = S.check_table(
            S.table(raw["bounds"], "bounds", src),
            {"min": Field(S.vec3), "max": Field(S.vec3)},
            "bounds",
            src,
        )
        lo, hi = np.array(b["min"]), np.array(b["max"])
        for i in range(3):
            if not lo[i] < hi[i]:
                raise InputError(
                    src, f"bounds.max[{i}]", f"must be > bounds.min[{i}] ({hi[i]:g} <= {lo[i]:g})"
                )
    else:
        lo, hi = shape.bounds()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(
                src,
                "bounds",
                "required: the shape is unbounded (a plane); give [bounds] min and max",
            )
        if np.any(hi <= lo):
            raise InputError(src, "shape", "the shape is empty (its bounding box has no volume)")
        pad = tolerances.BOUNDS_PAD_FRACTION * float(np.max(hi - lo))
        lo, hi = lo - pad, hi + pad

    if np.any(np.abs(np.stack([lo, hi])) > COORD_LIMIT):
        raise InputError(
            src,
            "bounds" if bounds_given else "shape",
            f"the bounds reach beyond +-{COORD_LIMIT:g}: not representable in the float32 kernels",
        )
    material = lighting.load_material(raw.get("material"), src, lights)
    texture = textures.load_texture(raw.get("texture"), src, base_dir, lights)
    scene = Scene(
        name=name,
        description=description,
        path=src,
        camera=camera,
        render=render,
        shape=shape,
        bounds=np.stack([lo, hi]),
        bounds_given=bounds_given,
        base_dir=base_dir,
        lights=lights,
        material=material,
        texture=texture,
    )
    if any(n.texture is not None and n.texture.type == "particle" for n in shape.walk()):
        raise InputError(
            src,
            "shape",
            "a particle texture is the scene's [texture] only (its channels cover the scene)",
        )
    expect = _expect(raw.get("expect", {}), src, scene)
    sweep = _sweep(raw.get("sweep", {}), src)
    return replace(scene, expect=expect, sweep=sweep)


def _camera(raw: dict, src: str) -> Camera:
    c = S.check_table(
        raw,
        {
            "eye": Field(S.vec3),
            "target": Field(S.vec3),
            "up": Field(S.vec3, (0.0, 1.0, 0.0)),
            "fov_y": Field(S.in_range(0, 180, lo_open=True, hi_open=True), 45.0),
            "size": Field(_size, (640, 480)),
        },
        "camera",
        src,
    )
    for k in ("eye", "target"):
        if max(abs(v) for v in c[k]) > COORD_LIMIT:
            raise InputError(
                src,
                f"camera.{k}",
                f"beyond +-{COORD_LIMIT:g}: not representable in the float32 kernels",
            )
    fwd = np.subtract(c["target"], c["eye"])
    if np.linalg.norm(fwd) == 0:
        raise InputError(src, "camera.target", "equals camera.eye: no view direction")
    S.vec3_nonzero(list(c["up"]), "camera.up", src)
    up = np.asarray(c["up"])
    cr = np.linalg.norm(np.cross(fwd / np.linalg.norm(fwd), up / np.linalg.norm(up)))
    if cr < UP_PARALLEL_SINE:
        raise InputError(src, "camera.up", "is parallel to the view direction (target - eye)")
    return Camera(**c)


def _size(v, key, src):
    if not isinstance(v, list) or len(v) != 2:
        raise InputError(src, key, f"expected [width, height], got {v!r}")
    w, h = (S.integer(1, MAX_SIDE)(x, f"{key}[{i}]", src) for i, x in enumerate(v))
    if w * h > MAX_PIXELS:
        raise InputError(src, key, f"{w}x{h} = {w * h} pixels; at most {MAX_PIXELS}")
    return (w, h)


def _node(
    raw: dict, key: str, src: str, depth: int, counter: list, base_dir: Path, lights: tuple = ()
) -> nodes.Node:
    if depth > MAX_DEPTH:
        raise InputError(src, key, f"nesting deeper than {MAX_DEPTH} levels")
    counter[0] += 1
    if counter[0] > MAX_NODES:
        raise InputError(
            src,
            key,
            f"more than {MAX_NODES} nodes (each is compiled into the kernels: "
            f"{MAX_NODES} take about half a minute to build); use a blobs node for many spheres",
        )
    if "type" not in raw:
        raise InputError(src, f"{key}.type", "required key is missing")
    t = S.string(raw["type"], f"{key}.type", src)
    cls = nodes.NODE_TYPES.get(t)
    if cls is None:
        raise InputError(
            src,
            f"{key}.type",
            f"unknown node type {t!r} (known: {', '.join(sorted(nodes.NODE_TYPES))})",
        )
    own = {k: v for k, v in raw.items() if k not in nodes.COMMON_KEYS and k != "children"}
    values = S.check_table(own, cls.FIELDS, key, src)
    kw = {"transform": nodes._transform_check(raw, key, src)}
    if "unsafe_bound_scale" in raw:
        kw["unsafe_bound_scale"] = S.positive(
            raw["unsafe_bound_scale"], f"{key}.unsafe_bound_scale", src
        )
    if "texture" in raw:
        kw["texture"] = textures.load_texture(
            raw["texture"], src, base_dir, lights, key=f"{key}.texture"
        )

    lo, hi = cls.ARITY
    if hi == 0:
        if "children" in raw:
            raise InputError(src, f"{key}.children", f"a {t} node has no children")
    else:
        ch = raw.get("children")
        if ch is None:
            raise InputError(src, f"{key}.children", "required key is missing")
        if not isinstance(ch, list) or not all(isinstance(c, dict) for c in ch):
            raise InputError(src, f"{key}.children", "expected a list of tables ([[...children]])")
        if not lo <= len(ch) <= hi:
            want = f"exactly {lo}" if lo == hi else f"{lo} to {hi}"
            raise InputError(src, f"{key}.children", f"{t} takes {want} children, got {len(ch)}")
        kw["children"] = tuple(
            _node(c, f"{key}.children[{i}]", src, depth + 1, counter, base_dir, lights)
            for i, c in enumerate(ch)
        )

    return cls(**cls.load_values(values, key, src, base_dir), **kw)


def _method_tables(raw, section: str, src: str):
    """(method, key path, table) of a per-method section ([expect] or [sweep]), each checked."""
    S.table(raw, section, src)
    for method, tab in raw.items():
        key = f"{section}.{method}"
        if method not in METHODS:
            raise InputError(src, key, f"unknown method (known: {', '.join(METHODS)})")
        yield method, key, S.table(tab, key, src)


def _expect(raw, src, scene: Scene) -> dict:
    out = {}
    for method, key, tab in _method_tables(raw, "expect", src):
        out[method] = _expect_entry(tab, method, key, src, backends=tuple(METHODS[method].backends))
    return out


def _expect_entry(
    tab: dict, method: str, key: str, src: str, backends: tuple = (), backend: str | None = None
) -> dict:
    """One [expect.M] table (or [expect.M.B], a backend's own, where `backend` names it): its
    params, bounds, known_limit, slack, and the backends' own tables under "backends"."""
    given = {
        **S.table(tab.get("params", {}), f"{key}.params", src),
        **({"backend": backend} if backend else {}),
    }
    given = _shader_path(given, src)
    entry = {
        "params": params.check_params(
            S.table(given, f"{key}.params", src), method, f"{key}.params", src
        ),
        "bounds": {},
        "known_limit": None,
        "slack": {},
        "backends": {},
    }
    if backend and "backend" in tab.get("params", {}) and tab["params"]["backend"] != backend:
        raise InputError(src, f"{key}.params.backend", f"the table is the {backend} backend's")
    for k, v in tab.items():
        if k == "params":
            continue
        if k in backends:  # [expect.M.B]: the backend's own bounds over M's
            entry["backends"][k] = _expect_entry(
                S.table(v, f"{key}.{k}", src), method, f"{key}.{k}", src, backend=k
            )
            continue
        if k == "slack":  # {metric: why its bound sits far above what is measured}
            for mk, why in S.table(v, f"{key}.slack", src).items():
                if mk not in tab or mk in ("params", "slack", "known_limit"):
                    raise InputError(src, f'{key}.slack."{mk}"', "names no bound of this table")
                entry["slack"][mk] = S.string(why, f'{key}.slack."{mk}"', src).strip()
                if not entry["slack"][mk]:
                    raise InputError(
                        src, f'{key}.slack."{mk}"', "give the reason the bound is slack"
                    )
            continue
        if k == "known_limit":  # the method is known to miss these bounds here, and why
            entry["known_limit"] = S.string(v, f"{key}.known_limit", src).strip() or None
            if entry["known_limit"] is None:
                raise InputError(
                    src, f"{key}.known_limit", "give the reason the method misses these bounds"
                )
            continue
        why = metrics_keys.bound_key_error(k)
        if why:
            raise InputError(src, f'{key}."{k}"', why)
        entry["bounds"][k] = S.nonnegative(v, f'{key}."{k}"', src)
    return entry


def not_run(scene: Scene, method: str, backend: str | None) -> str | None:
    """Why `method` on `backend` does not run `scene` ("not run: GLSL map" where OpenCL would have
    to run a user's GLSL), or None where it does; a node the method never takes (a mesh for the
    analytic tracers) is "" (no column: the method does not take the scene)."""
    need = METHODS[method].needs_on(backend)
    if need in scene.supports:
        return None
    others = [n for n in scene.shape.walk() if not isinstance(n, nodes.GLSLMap)]
    if scene.user_maps and all(need in n.SUPPORTS for n in others):
        return "not run: GLSL map (OpenCL cannot run a user's GLSL)"
    return ""


def tracer_runs(scene: Scene, methods=None) -> list[tuple[str, str | None, dict]]:
    """(method, backend, given parameters) of each tracer on each of its backends that runs the
    scene: its input supported (`not_run`), its optional part here, the parameters it must be
    given (`Method.requires`: a user's raymarcher) named by the scene's [expect.M]; the given
    parameters are [expect.M(.B)]'s, with the backend."""
    from ..methods import TRACERS, available

    out = []
    for method in methods or TRACERS:
        m = METHODS[method]
        for b in m.backends:
            if not_run(scene, method, b) is not None or not available(method, b):
                continue
            exp = expectation(scene, method, b)
            given = dict(exp["params"]) if exp else ({"backend": b} if len(m.backends) > 1 else {})
            if all(k in given for k in m.requires):
                out.append((method, b, given))
    return out


def _shader_path(given: dict, src: str) -> dict:
    """A ``shader`` parameter (a user's raymarcher) resolved against the scene file's folder."""
    if isinstance(given.get("shader"), str):
        from ..fileio import real_path

        given = {**given, "shader": str(real_path(Path(src).parent / given["shader"]))}
    return given


def expectation(scene: Scene, method: str, backend: str | None = None) -> dict | None:
    """What the scene expects of `method` on `backend` (None: the backend its [expect.M] params
    name, else the default): [expect.M] with [expect.M.B]'s bounds, params, known_limit and slack
    over it.  A backend that renders geometry only (`Backend.lit`) is not judged on the lit
    metrics: their bounds move to ``not_judged`` with the reason.  None where the scene has no
    [expect.M]."""
    base = scene.expect.get(method)
    if base is None:
        return None
    m = METHODS[method]
    b = backend or base["params"].get("backend") or (next(iter(m.backends), None))
    own = base["backends"].get(b, {})
    out = {
        "params": {
            **base["params"],
            **own.get("params", {}),
            **({"backend": b} if b and len(m.backends) > 1 else {}),
        },
        "bounds": {**base["bounds"], **own.get("bounds", {})},
        "known_limit": own.get("known_limit") or base["known_limit"],
        "slack": {**base["slack"], **own.get("slack", {})},
        "not_judged": {},
        "backend": b,
    }
    if b and not m.backend(b).lit:
        for k in [k for k in out["bounds"] if metrics_keys.is_lit(k)]:
            del out["bounds"][k]
            out["not_judged"][k] = f"the {b} backend renders geometry only (no shading)"
    return out


def _sweep(raw, src) -> dict:
    out = {}
    for method, key, tab in _method_tables(raw, "sweep", src):
        out[method] = {}
        for k, vals in tab.items():
            if not isinstance(vals, list) or not vals:
                raise InputError(src, f"{key}.{k}", "expected a non-empty list of values")
            if k not in METHODS[method].params:
                params.check_params({k: None}, method, key, src)  # raises: names the known ones
            out[method][k] = [
                params.PARAMS[k].check(v, f"{key}.{k}[{i}]", src) for i, v in enumerate(vals)
            ]
    return out
