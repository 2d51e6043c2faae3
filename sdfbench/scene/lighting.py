"""The scene's lights and material (``[[light]]``, ``[material]``: docs/design.md, Shading and
textures) and how they shade a hit: ambient plus Lambert diffuse plus optional Blinn-Phong
specular, in linear RGB.

Every frame is shaded by this one formula (`shade_point`, written against the math backend: the
tracers' shading pass runs its OpenCL form on what they traced, the reference its numpy float64
form from its certified depth and true normals), so a difference in
`color` is a difference in geometry (or in the texture), never in shading code.  A light reaches
every hit that faces it and is not in its shadow (the frame's ``shadow`` mask, where it has one);
a texture's albedo (`sdfbench.scene.textures`) multiplies the diffuse colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import schema as S
from .schema import Field

MAX_LIGHTS = 8


@dataclass(frozen=True)
class Light:
    """``type`` "directional" (``to_light``: unit, from the surface toward the light) or "point"
    (``position``); ``intensity`` scales its diffuse and specular terms."""

    type: str
    intensity: float = 1.0
    to_light: tuple | None = None
    position: tuple | None = None

    def direction(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) unit vectors from the points p toward the light."""
        if self.type == "directional":
            return np.broadcast_to(np.asarray(self.to_light, float), p.shape)
        v = np.asarray(self.position, float) - p
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


@dataclass(frozen=True)
class Material:
    diffuse: tuple = (0.8, 0.8, 0.8)
    ambient: float = 0.1
    specular: float = 0.0
    shininess: float = 32.0


def _unit_color(v, key, src):
    c = S.vec3(v, key, src)
    for i, x in enumerate(c):
        if not 0.0 <= x <= 1.0:
            raise InputError(src, f"{key}[{i}]", f"must be in [0, 1] (linear RGB), got {x:g}")
    return c


MATERIAL_FIELDS = {
    "diffuse": Field(_unit_color, (0.8, 0.8, 0.8)),
    "ambient": Field(S.in_range(0.0, 1.0), 0.1),
    "specular": Field(S.in_range(0.0, 1.0), 0.0),
    "shininess": Field(S.in_range(1.0, 10_000.0), 32.0),
}


def load_lights(raw, src: str) -> tuple[Light, ...]:
    """``[[light]]`` (an array of tables) -> Light, each checked; () where absent."""
    if raw is None:
        return ()
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise InputError(src, "light", "expected an array of tables ([[light]])")
    if not 1 <= len(raw) <= MAX_LIGHTS:
        raise InputError(src, "light", f"{len(raw)} lights: give 1 to {MAX_LIGHTS}")
    out = []
    for i, t in enumerate(raw):
        key = f"light[{i}]"
        kind = (
            S.choice("directional", "point")(t.get("type"), f"{key}.type", src)
            if "type" in t
            else None
        )
        if kind is None:
            raise InputError(
                src, f"{key}.type", 'required key is missing ("directional" or "point")'
            )
        needs = "to_light" if kind == "directional" else "position"
        v = S.check_table(
            t,
            {
                "type": Field(S.string),
                "intensity": Field(S.positive, 1.0),
                needs: Field(S.vec3_nonzero if needs == "to_light" else S.vec3),
            },
            key,
            src,
        )
        if needs == "to_light":
            d = np.asarray(v["to_light"], float)
            v["to_light"] = tuple((d / np.linalg.norm(d)).tolist())  # normalised at load
        out.append(Light(**v))
    return tuple(out)


def load_material(raw, src: str, lights: tuple) -> Material | None:
    if raw is None:
        return Material() if lights else None
    if not lights:
        raise InputError(
            src,
            "material",
            "has no effect without [[light]] (a scene without lights renders geometry only)",
        )
    return Material(
        **S.check_table(S.table(raw, "material", src), MATERIAL_FIELDS, "material", src)
    )


def to_data(lights: tuple, material: Material | None) -> dict:
    """Plain data for the scene hash and reports ({} without lights, so geometry-only scenes keep
    their hashes)."""
    if not lights:
        return {}
    return {"lights": [l.__dict__ for l in lights], "material": material.__dict__}


def shade_point(m, lights: tuple, material: Material, p, n, view, lit, albedo=None):
    """(r, g, b) of hits, written once against the math backend (numpy float64 for the reference,
    the OpenCL ``scene_shade`` of the tracers' shading pass): ambient x diffuse, plus per light
    intensity x (diffuse x max(n . l, 0) + specular x max(n . h, 0)^shininess) where the hit faces
    the light and its shadow ray got through (h: the half vector between l and the view), clamped
    to [0, 1].  p, n, view: 3 components each (view: toward the eye); lit: per light 1 or 0;
    albedo: a texture's 3 components (multiplying the diffuse colour), or None."""
    kd = (
        [k * a for k, a in zip(material.diffuse, albedo)]
        if albedo is not None
        else list(material.diffuse)
    )
    rgb = [k * material.ambient for k in kd]
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    for i, light in enumerate(lights):
        if light.type == "directional":
            l = list(light.to_light)
        else:
            v = [c - q for c, q in zip(light.position, p)]
            inv = 1.0 / m.sqrt(m.max(dot(v, v), 1e-300))
            l = [c * inv for c in v]
        ndl = dot(n, l)
        on = m.select(m.less(0.0, ndl), lit[i], 0.0)
        term = [k * m.max(ndl, 0.0) for k in kd]
        if material.specular > 0:
            h = [a + b for a, b in zip(l, view)]
            inv = 1.0 / m.sqrt(m.max(dot(h, h), 1e-300))
            spec = m.pow(m.max(dot(n, h) * inv, 0.0), material.shininess) * material.specular
            term = [t + spec for t in term]
        rgb = [c + t * on * light.intensity for c, t in zip(rgb, term)]
    return tuple(m.clamp(c, 0.0, 1.0) for c in rgb)


def shade(
    lights: tuple,
    material: Material,
    hit: np.ndarray,
    p: np.ndarray,
    n: np.ndarray,
    view: np.ndarray,
    shadow: np.ndarray | None = None,
    albedo: np.ndarray | None = None,
) -> np.ndarray:
    """`shade_point` in numpy float64 over a frame.

    Parameters
    ----------
    hit : (H, W) bool
    p, n, view : (H, W, 3) float
        Hit points, unit normals and unit vectors from the hit toward the eye.
    shadow : (H, W, n_lights) uint8, optional
        0 lit, 1 in shadow, 2 undecided (shaded as lit); None: every light reaches every hit.
    albedo : (H, W, 3) float, optional
        A texture's linear RGB.

    Returns
    -------
    (H, W, 3) float32 in [0, 1], 0 off the hits.
    """
    from .evaluate import NumpyMath

    lit = [
        np.ones(hit.shape) if shadow is None else (shadow[..., i] != 1).astype(float)
        for i in range(len(lights))
    ]
    split = lambda a: tuple(np.moveaxis(np.asarray(a, float), -1, 0))
    rgb = shade_point(
        NumpyMath,
        lights,
        material,
        split(p),
        split(n),
        split(view),
        lit,
        None if albedo is None else split(albedo),
    )
    rgb = np.stack(np.broadcast_arrays(*rgb), -1)
    return np.where(hit[..., None], rgb, 0.0).astype(np.float32)


def shade_frame(scene, frame, albedo: np.ndarray | None = None) -> np.ndarray:
    """`shade` of a frame of `scene` (its camera at the frame's size): points from depth along the
    camera's rays, the frame's normals and shadows, and the texture's `albedo` where it has one."""
    H, W = frame.depth.shape
    o, d = scene.camera.with_size((W, H)).rays()
    hit = frame.hit
    t = np.where(hit, frame.depth.astype(np.float64), 0.0)
    p = o + t[..., None] * d
    return shade(
        scene.lights,
        scene.material,
        hit,
        p,
        frame.normal.astype(np.float64),
        -d,
        frame.extra.get("shadow"),
        albedo,
    )
