"""Textures of a surface that has no (u, v) (docs/design.md, Shading and textures; the method's
section 4): the scene's ``[texture]``, an albedo that modulates the material's diffuse colour.

Each texture is written once against the math backend (``m.floor``, ``m.image``, ...), like the
nodes: `sdfbench.scene.evaluate.NumpyMath` gives the float64 albedo of the reference,
`sdfbench.codegen.writer.CLWriter` the OpenCL ``scene_albedo`` of the tracers' texture pass.

- ``planar``: (u, v) = two coordinates of the bounds-normalised position (``axis`` is the one
  dropped; the other two in x, y, z order);
- ``triplanar``: the three planar lookups weighted by |n| normalised to sum 1;
- ``perlin``: fBm of 3D gradient noise (Perlin 2002), frequency doubling and amplitude halving per
  octave, ``octaves`` of them, or with ``until_pixel`` up to where the wavelength reaches the pixel
  footprint at the hit (t x 2 tan(fov / 2) / H), the last one faded in by its fraction.

The pattern is ``checker = {scale = N}`` (N x N squares over the unit square, two tones) or an
``image`` (a PNG beside the scene file, sRGB decoded to linear, bilinear, repeating; v = 0 is the
image's top row).

- ``particle`` (Wyvill's projection): from the hit, follow grad f / |grad f| (toward the helper) to
  its crossing of a sphere ``helper``; (u, v) from the helper point seen from its centre.  The
  reference follows the exact flow per pixel in float64 (`particle_flow`); the tracers, as the
  method does, read the helper point from channels precomputed on a grid of ``res`` samples
  (`flow_channels`: the exact flow from each sample of the cells that hold the surface) by
  trilinear interpolation.  Where the gradient vanishes (outside every blob's support, or at a
  blob's centre) or the budget runs out, the nearest helper point is used and ``uv_fallback`` set.

Any node may carry its own texture (``texture = {...}``, the same keys); `Node.albedo` resolves
which applies at a point: a node's own texture, else the one it inherits (the scene's [texture]);
of an operator's children, the one that decides f (union: the smallest f, intersection and
difference: the largest), blended by the weight for morph and by the smooth minimum's blend
factor for smooth_union.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import schema as S
from .schema import Field

CHECKER_TONES = ((1.0, 1.0, 1.0), (0.15, 0.15, 0.15))  # linear albedo of the two squares
AXES = {"x": 0, "y": 1, "z": 2}
IMAGE_MAX_SIDE = 4096
MAX_OCTAVES = 12  # perlin: each octave is 8 gradient lookups at every hit
UV_TYPES = (
    "planar",
    "particle",
)  # the textures with (u, v) (a frame's `uv` where the scene's texture is one)


@dataclass(frozen=True)
class Texture:
    """type: "planar" or "triplanar"; axis (planar); checker scale or an image (linear RGB
    (h, w, 3) float64, read once at load; `image_hash` for the scene hash)."""

    type: str
    axis: str = "y"
    checker: int | None = None
    image_file: str | None = None
    image_hash: str | None = None
    image: np.ndarray | None = field(default=None, repr=False, compare=False)
    base_frequency: float = 4.0  # perlin: octave 0's frequency (cycles per scene unit)
    octaves: int = 6  # perlin: how many (the most, with until_pixel)
    until_pixel: bool = False  # perlin: stop where the wavelength reaches the pixel footprint
    seed: int = 0
    helper: tuple | None = None  # particle: (centre (3,), radius) of the sphere helper
    res: int = 64  # particle: samples along the longest axis of the channels' grid
    precompute: bool = (
        True  # particle: read the helper point from channels (the method), else flow per pixel
    )
    channels: object = field(
        default=None, repr=False, compare=False
    )  # particle: Channels, built for the scene

    def to_data(self) -> dict:
        out = {
            "type": self.type,
            "axis": self.axis,
            "checker": self.checker,
            "image": self.image_hash,
        }
        if self.type == "perlin":
            out = {
                "type": "perlin",
                "base_frequency": self.base_frequency,
                "octaves": self.octaves,
                "until_pixel": self.until_pixel,
                "seed": self.seed,
            }
        if self.type == "particle":
            out = {
                "type": "particle",
                "checker": self.checker,
                "image": self.image_hash,
                "helper": [list(self.helper[0]), self.helper[1]],
                "res": self.res,
                "precompute": self.precompute,
            }
        return out

    @property
    def texels(self) -> list:
        """[width, height] of the pattern in texels: the image's, or the checker's squares."""
        return (
            [self.checker] * 2
            if self.checker is not None
            else [int(self.image.shape[1]), int(self.image.shape[0])]
        )

    def octave_weights(self, m, footprint):
        """The amplitude of each octave o: 0.5^o, times, with until_pixel, clamp(o_max + 1 - o, 0, 1)
        where o_max = log2(1 / (base_frequency x footprint)) is the octave whose wavelength is the
        footprint: the last octave fades in with t instead of the count jumping."""
        if not self.until_pixel:
            return [0.5**o for o in range(self.octaves)]
        o_max = m.log2(1.0 / (footprint * self.base_frequency))
        return [m.clamp(o_max + (1.0 - o), 0.0, 1.0) * (0.5**o) for o in range(self.octaves)]

    def perlin(self, m, x, y, z, footprint):
        """(r, g, b): fBm of `gradient_noise`, frequency doubling and amplitude halving per octave,
        mapped from about [-1, 1] onto the two checker tones."""
        total, norm = 0.0, sum(0.5**o for o in range(self.octaves))
        for o, w in enumerate(self.octave_weights(m, footprint)):
            f = self.base_frequency * 2.0**o
            total = gradient_noise(m, self.seed, x * f, y * f, z * f) * w + total
        k = m.clamp(
            total * (1.2 / norm) + 0.5, 0.0, 1.0
        )  # fBm stays near 0: stretched for contrast
        (a0, a1, a2), (b0, b1, b2) = CHECKER_TONES
        return tuple(k * (b - a) + a for a, b in zip((a0, a1, a2), (b0, b1, b2)))

    def uv(self, m, lo, hi, x, y, z):
        """(u, v, fallback) of a texture that has them (`UV_TYPES`): planar's two bounds-normalised
        coordinates (fallback 0); particle's from the helper point (`helper_point`)."""
        if self.type == "planar":
            a, b = (
                (c - l) * (1.0 / (h - l))
                for i, (c, l, h) in enumerate(zip((x, y, z), lo, hi))
                if i != AXES[self.axis]
            )
            return a, b, 0.0
        qx, qy, qz, fb = self.helper_point(m, x, y, z)
        u, v = helper_uv(m, self.helper[0], self.helper[1], qx, qy, qz)
        return u, v, fb

    def helper_point(self, m, x, y, z):
        """(qx, qy, qz, fallback): the particle projection's helper point.  precompute (the method):
        read back from the channels by trilinear interpolation, fallback 1 where one of the samples
        read fell back (its channel is above 0); else the flow itself per point (`m.particle_flow`,
        the OpenCL form of `particle_flow`; the numpy reference calls `particle_flow` directly)."""
        if not self.precompute:
            return m.particle_flow(self.helper[0], self.helper[1], x, y, z)
        ch = self.channels
        if ch is None:
            raise ValueError(
                "a precomputed particle texture has no channels yet (trace.particle.with_channels builds them)"
            )
        q = [m.grid_lookup(ch.values[..., k], ch.origin, ch.h, x, y, z) for k in range(4)]
        return q[0], q[1], q[2], m.less(0.0, q[3])

    def pattern(self, m, u, v):
        """(r, g, b) of the pattern at (u, v)."""
        if self.checker is not None:
            k = m.floor(u * self.checker) + m.floor(v * self.checker)
            odd = k - m.floor(k * 0.5) * 2.0  # 0 or 1
            (a0, a1, a2), (b0, b1, b2) = CHECKER_TONES
            return tuple(odd * (b - a) + a for a, b in zip((a0, a1, a2), (b0, b1, b2)))
        return m.image(self.image, u - m.floor(u), v - m.floor(v))

    def albedo(self, m, lo, hi, x, y, z, nx, ny, nz, footprint=None):
        """(r, g, b) at surface points (x, y, z) with unit normals n; lo, hi the scene bounds;
        footprint: a pixel's width at the hit (perlin's until_pixel)."""
        if self.type == "perlin":
            return self.perlin(m, x, y, z, footprint)
        if self.type in UV_TYPES:
            u, v, _ = self.uv(m, lo, hi, x, y, z)
            return self.pattern(m, u, v)
        s = [(c - l) * (1.0 / (h - l)) for c, l, h in zip((x, y, z), lo, hi)]
        w = [m.abs(nx), m.abs(ny), m.abs(nz)]
        total = w[0] + w[1] + w[2]
        out = [0.0, 0.0, 0.0]
        for drop in range(3):
            a, b = (s[i] for i in range(3) if i != drop)
            rgb = self.pattern(m, a, b)
            wd = w[drop] / total
            out = [o + c * wd for o, c in zip(out, rgb)]
        return tuple(out)


# Perlin's improved noise (2002): a permutation of 0..255 (from the seed, doubled so that sums of an
# entry and a coordinate index it without a modulo), and the 12 edge gradients of the cube, kept per
# hash value as three tables (no modulo in the kernels either).
_GRADIENTS = np.array(
    [
        [1, 1, 0],
        [-1, 1, 0],
        [1, -1, 0],
        [-1, -1, 0],
        [1, 0, 1],
        [-1, 0, 1],
        [1, 0, -1],
        [-1, 0, -1],
        [0, 1, 1],
        [0, -1, 1],
        [0, 1, -1],
        [0, -1, -1],
    ],
    float,
)


def uv_texture(root, texture) -> bool:
    """Whether a frame of a scene (its tree `root`, its [texture]) has `uv`: the scene's texture
    has (u, v) (`UV_TYPES`) and no node has a texture of its own."""
    return texture is not None and texture.type in UV_TYPES and not root.textured


def noise_tables(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(perm (512,), grad (512, 3)) float64 of a seed."""
    perm = np.random.default_rng(seed).permutation(256).astype(np.float64)
    perm = np.concatenate([perm, perm])
    return perm, _GRADIENTS[perm.astype(int) % 12]


def gradient_noise(m, seed: int, x, y, z):
    """Perlin gradient noise at (x, y, z), about [-1, 1]: the lattice cell from floor, a quintic
    fade, the dot products of the corners' gradients with the offsets, blended trilinearly."""
    perm, grad = noise_tables(seed)
    cells = [m.floor(c) for c in (x, y, z)]
    frac = [c - i for c, i in zip((x, y, z), cells)]
    idx = [i - m.floor(i * (1.0 / 256)) * 256.0 for i in cells]  # 0..255, exact in float32 too
    fade = [f * f * f * (f * (f * 6.0 - 15.0) + 10.0) for f in frac]

    def corner(cx, cy, cz):
        h = m.table(perm, m.table(perm, m.table(perm, idx[0] + cx) + (idx[1] + cy)) + (idx[2] + cz))
        return (
            m.table(grad[:, 0], h) * (frac[0] - cx)
            + m.table(grad[:, 1], h) * (frac[1] - cy)
            + m.table(grad[:, 2], h) * (frac[2] - cz)
        )

    def lerp(a, b, t):
        return (b - a) * t + a

    c = {
        (i, j, k): corner(float(i), float(j), float(k))
        for i in (0, 1)
        for j in (0, 1)
        for k in (0, 1)
    }
    x00, x10 = lerp(c[0, 0, 0], c[1, 0, 0], fade[0]), lerp(c[0, 1, 0], c[1, 1, 0], fade[0])
    x01, x11 = lerp(c[0, 0, 1], c[1, 0, 1], fade[0]), lerp(c[0, 1, 1], c[1, 1, 1], fade[0])
    return lerp(lerp(x00, x10, fade[1]), lerp(x01, x11, fade[1]), fade[2])


def lattice_disagreements(texture: "Texture", p: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """(n,) bool: points where float32 and float64 floor of an octave's lattice coordinate differ
    (the point lies within float32 rounding of a cell face: there the two noises are different cells)."""
    out = np.zeros(len(p), bool)
    for o in range(texture.octaves):
        f = texture.base_frequency * 2.0**o
        out |= np.any(
            np.floor((p.astype(np.float32) * np.float32(f)).astype(np.float64)) != np.floor(p * f),
            -1,
        )
    return out


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def load_texture(raw, src: str, base_dir, lights: tuple, key: str = "texture") -> Texture | None:
    """A texture table at `key` ([texture], or a node's ``texture = {...}``); None where absent."""
    if raw is None:
        return None
    if not lights:
        raise InputError(
            src, key, "has no effect without [[light]] (a texture modulates the shading)"
        )
    return _texture(raw, src, base_dir, key)


def _texture(raw, src: str, base_dir, key: str) -> Texture:
    S.table(raw, key, src)
    kind = raw.get("type")
    if kind not in ("planar", "triplanar", "perlin", "particle"):
        raise InputError(
            src, f"{key}.type", f"must be planar, triplanar, perlin or particle, got {kind!r}"
        )
    if kind == "perlin":
        return _perlin(raw, src, key)
    helper, res, precompute = None, 64, True
    if kind == "particle":
        raw, helper, res, precompute = _particle_options(raw, src, key)
    v = S.check_table(
        raw,
        {
            "type": Field(S.string),
            "axis": Field(S.choice(*AXES), "y"),
            "checker": Field(S.table, None),
            "image": Field(S.string, None),
        },
        key,
        src,
    )
    if (v["checker"] is None) == (v["image"] is None):
        raise InputError(src, key, 'give one of checker = {scale = N} or image = "file.png"')
    if kind == "triplanar" and "axis" in raw:
        raise InputError(src, f"{key}.axis", "only planar drops an axis")
    if v["checker"] is not None:
        c = S.check_table(v["checker"], {"scale": Field(S.integer(1, 4096))}, f"{key}.checker", src)
        return Texture(
            type=kind,
            axis=v["axis"],
            checker=c["scale"],
            helper=helper,
            res=res,
            precompute=precompute,
        )
    from ..fileio import real_path

    path = real_path(Path(base_dir) / v["image"])
    content, rgb = _image(path, src, f"{key}.image")
    return Texture(
        type=kind,
        axis=v["axis"],
        image_file=str(path),
        image_hash="sha256:" + hashlib.sha256(content).hexdigest(),
        image=rgb,
        helper=helper,
        res=res,
        precompute=precompute,
    )


def _perlin(raw, src: str, key: str) -> Texture:
    """A ``perlin`` texture table."""
    v = S.check_table(
        raw,
        {
            "type": Field(S.string),
            "base_frequency": Field(S.positive, 4.0),
            "octaves": Field(S.integer(1, MAX_OCTAVES), 6),
            "until_pixel": Field(S.boolean, False),
            "seed": Field(S.integer(0, 2**31 - 1), 0),
        },
        key,
        src,
    )
    return Texture(
        type="perlin",
        base_frequency=v["base_frequency"],
        octaves=v["octaves"],
        until_pixel=v["until_pixel"],
        seed=v["seed"],
    )


def _particle_options(raw, src: str, key: str):
    """A ``particle`` texture's own keys: (the table without them, helper (center, radius), res,
    precompute); the rest of the table is a planar texture's."""
    raw = dict(raw)
    hraw = S.check_table(
        S.table(
            raw.pop("helper", None) if "helper" in raw else _missing(src, f"{key}.helper"),
            f"{key}.helper",
            src,
        ),
        {
            "type": Field(S.choice("sphere")),
            "center": Field(S.vec3, (0.0, 0.0, 0.0)),
            "radius": Field(S.positive),
        },
        f"{key}.helper",
        src,
    )
    helper = (tuple(hraw["center"]), float(hraw["radius"]))
    res = S.integer(8, 256)(raw.pop("res"), f"{key}.res", src) if "res" in raw else 64
    precompute = (
        S.boolean(raw.pop("precompute"), f"{key}.precompute", src) if "precompute" in raw else True
    )
    return raw, helper, res, precompute


def _image(path: Path, src: str, key: str) -> tuple[bytes, np.ndarray]:
    """A texture image's file content and its linear RGB (H, W, 3) float64; a file that is not
    an image, or declares more than IMAGE_MAX_SIDE on a side, is refused before it is decoded."""
    from ..fileio import read_input

    try:
        content = read_input(path, "texture image")  # a regular file of bounded size
    except InputError as e:
        raise InputError(src, key, f"{path}: {e.message}") from None
    try:
        import io

        from PIL import Image

        img = Image.open(io.BytesIO(content))  # reads the header only: the declared size first
        if max(img.size) > IMAGE_MAX_SIDE:  # a decompression bomb is refused before it is decoded
            raise InputError(
                src,
                key,
                f"{path.name} declares {img.size[0]}x{img.size[1]}, larger than "
                f"{IMAGE_MAX_SIDE} on a side",
            )
        img.load()
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 (any decoder failure is bad input here)
        raise InputError(src, key, f"{path.name} is not an image PIL can read: {e}") from None
    return content, _srgb_to_linear(np.asarray(img.convert("RGB"), np.float64) / 255.0)


def _missing(src, key):
    raise InputError(src, key, "required key is missing")


CHANNEL_NAMES = (
    "helper_x",
    "helper_y",
    "helper_z",
    "fallback",
)  # a grid file's `channels`, named in its meta


@dataclass(frozen=True)
class Channels:
    """The particle projection precomputed into a grid (the method's extra texture channels, its
    float4 texture): values (nx, ny, nz, 4) float64 at samples origin + h * i, read back by trilinear
    interpolation: the helper point q (it interpolates without the u seam that u and v would have)
    and 1 where the sample's flow fell back, else 0.  Computed by the flow for the samples of the
    cells that hold the surface; the others hold their own nearest helper point (and 0).
    flowed: how many samples were flowed; fallback: how many of them fell back."""

    values: np.ndarray
    origin: np.ndarray
    h: float
    flowed: int
    fallback: int


def flow_channels(texture: Texture, f, g, flow=None) -> Channels:
    """The channels of a particle texture on the grid `g` (a `sampling.Grid` over the scene bounds:
    `sdfbench.trace.particle.build_channels` makes it and checks its memory), `f` the scene's
    float64 function.  flow: points (n, 3) -> (q (n, 3), fallback (n,) bool), by default the numpy
    `particle_flow` (the OpenCL one: `sdfbench.trace.particle.device_flow`)."""
    pts = np.stack(np.meshgrid(*g.axes(), indexing="ij"), -1)
    fv = f(pts.reshape(-1, 3)).reshape(g.shape)
    inside = fv < 0
    # the cells with a sign change, and their corners: all a hit's interpolation reads
    cell = np.zeros(tuple(n - 1 for n in g.shape), bool)
    corners = [
        inside[i : i + cell.shape[0], j : j + cell.shape[1], k : k + cell.shape[2]]
        for i in (0, 1)
        for j in (0, 1)
        for k in (0, 1)
    ]
    cell = np.any(corners, 0) & ~np.all(corners, 0)
    band = np.zeros(g.shape, bool)
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                band[i : i + cell.shape[0], j : j + cell.shape[1], k : k + cell.shape[2]] |= cell
    c, r = np.asarray(texture.helper[0], float), texture.helper[1]
    v = pts - c
    q = c + r * v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)
    fl, fb = (flow or (lambda p: particle_flow(f, p, c, r)))(pts[band])
    q[band] = fl
    fallback = np.zeros(g.shape)
    fallback[band] = fb
    return Channels(
        np.concatenate([q, fallback[..., None]], -1), g.origin, g.h, int(band.sum()), int(fb.sum())
    )


# ------------------------------------------------------------------------- particle-based projection
PARTICLE_STEPS = 400  # the exact flow's step budget per point
PARTICLE_GRAD_H = 1e-6  # central-difference step of grad f (float64)
PARTICLE_TINY_GRAD = (
    1e-9  # |grad f| below this: the field is flat here (outside every blob's support)
)
PARTICLE_MIN_STEP = 1e-4  # the shortest step, in helper radii
PARTICLE_CL = {
    "STEPS": PARTICLE_STEPS,
    "TINY_GRAD": PARTICLE_TINY_GRAD,
    "MIN_STEP": PARTICLE_MIN_STEP,
}  # particle.cl's


def particle_grad_h(double: bool, radius: float) -> float:
    """grad f's central-difference step of the OpenCL flow: `PARTICLE_GRAD_H` in double; in float,
    2^-10 of the helper radius (1e-6 would be below float32's resolution of f)."""
    return PARTICLE_GRAD_H if double else radius * 2.0**-10


def helper_uv(m, c, r, qx, qy, qz):
    """(u, v) of a point q seen from the sphere helper's centre (docs/design.md, Shading and
    textures): e = (q - c) / |q - c|, u = 0.5 + atan2(e_z, e_x) / 2 pi,
    v = acos(clamp(e_y, -1, 1)) / pi (v = 0 at the +y pole)."""
    ex, ey, ez = qx - c[0], qy - c[1], qz - c[2]
    inv = 1.0 / m.sqrt(ex * ex + ey * ey + ez * ez)
    u = m.atan2(ez * inv, ex * inv) * (0.5 / math.pi) + 0.5
    v = m.acos(m.clamp(ey * inv, -1.0, 1.0)) * (1.0 / math.pi)
    return u, v


def particle_flow(
    f, p: np.ndarray, c, r: float, steps: int = PARTICLE_STEPS
) -> tuple[np.ndarray, np.ndarray]:
    """The exact particle projection (Wyvill's), float64: from each point p (n, 3) follow
    grad f / |grad f| (outward from the helper's inside, inward from outside) to the helper
    sphere (centre c, radius r), midpoint steps no longer than a tenth of the distance left (at
    least r / 1e4), the crossing interpolated.  Where the gradient vanishes or the budget runs out,
    the nearest helper point.  f: points (k, 3) -> (k,).  Returns (q (n, 3), fallback (n,) bool)."""
    c = np.asarray(c, float)
    x = np.array(p, float)
    sign = np.where(np.linalg.norm(x - c, axis=-1) < r, 1.0, -1.0)  # toward the helper
    done = np.zeros(len(x), bool)
    fallback = np.zeros(len(x), bool)
    q = np.zeros_like(x)
    eye = np.eye(3) * PARTICLE_GRAD_H

    def direction(y):
        g = np.stack([(f(y + e) - f(y - e)) / (2 * PARTICLE_GRAD_H) for e in eye], -1)
        n = np.linalg.norm(g, axis=-1, keepdims=True)
        return g / np.maximum(n, 1e-300), n[:, 0]

    for _ in range(steps):
        act = ~done
        if not act.any():
            break
        y = x[act]
        gap = np.abs(np.linalg.norm(y - c, axis=-1) - r)
        h = np.maximum(0.1 * gap, r * PARTICLE_MIN_STEP)
        d1, n1 = direction(y)
        d2, n2 = direction(y + (0.5 * h * sign[act])[:, None] * d1)
        flat = (n1 < PARTICLE_TINY_GRAD) | (n2 < PARTICLE_TINY_GRAD)
        y2 = y + (h * sign[act])[:, None] * d2
        r1, r2 = np.linalg.norm(y - c, axis=-1), np.linalg.norm(y2 - c, axis=-1)
        crossed = (r1 - r) * (r2 - r) <= 0
        a = np.where(crossed, (r - r1) / np.where(r2 != r1, r2 - r1, 1.0), 0.0)
        idx = np.flatnonzero(act)
        hitq = y + a[:, None] * (y2 - y)
        q[idx[crossed & ~flat]] = hitq[crossed & ~flat]
        fallback[idx[flat]] = True
        done[idx[crossed | flat]] = True
        x[idx[~crossed & ~flat]] = y2[~crossed & ~flat]
        x[idx[flat]] = y[flat]
    fallback |= ~done
    last = ~done | fallback
    v = x[last] - c
    q[last] = c + r * v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)
    return q, fallback


def exact_albedo(texture: Texture, f, p: np.ndarray):
    """The reference's particle texture: the exact flow from each hit p (n, 3) in float64 (not
    the channels).  Returns (rgb (n, 3), uv (n, 2), fallback (n,) bool)."""
    from .evaluate import NumpyMath

    q, fb = particle_flow(f, p, *texture.helper)
    u, v = helper_uv(NumpyMath, texture.helper[0], texture.helper[1], *q.T)
    rgb = texture.pattern(NumpyMath, u, v)
    return np.stack(np.broadcast_arrays(*rgb), -1), np.stack([u, v], -1), fb
