"""Shading (``[[light]]``, ``[material]``): the schema's errors, the hash, every frame shaded
against the closed form's shading of a sphere, and the shaded comparison (PSNR, SSIM)."""

import copy

import numpy as np
import pytest
from closed_form import ray_sphere
from conftest import ROOT

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.errors import InputError
from sdfbench.scene import model as S
from sdfbench.truth.reference import reference_frame

BASE = {
    "camera": {"eye": [0.3, 0.4, -3.0], "target": [0, 0, 0], "size": [64, 48], "fov_y": 45.0},
    "shape": {"type": "sphere", "radius": 1.0},
    "light": [
        {"type": "directional", "to_light": [0.4, 1.0, -0.3]},
        {"type": "point", "position": [-2.0, 1.0, -2.0], "intensity": 0.5},
    ],
    "material": {"diffuse": [0.9, 0.5, 0.2], "ambient": 0.05, "specular": 0.4, "shininess": 16.0},
}


def scene(**changes):
    raw = copy.deepcopy(BASE)
    raw.update(changes)
    return S.from_dict(raw, source="lit.toml")


@pytest.mark.parametrize(
    "light,key",
    [
        ([{"type": "spot", "to_light": [0, 1, 0]}], "light[0].type"),
        ([{"to_light": [0, 1, 0]}], "light[0].type"),
        ([{"type": "directional"}], "light[0].to_light"),
        ([{"type": "directional", "to_light": [0, 0, 0]}], "light[0].to_light"),
        ([{"type": "point", "position": [0, 1, 0], "to_light": [0, 1, 0]}], "light[0].to_light"),
        ([{"type": "point", "position": [0, 1, 0], "intensity": -1}], "light[0].intensity"),
        ({"type": "point", "position": [0, 1, 0]}, "light"),
        ([{"type": "point", "position": [0, 1, 0]}] * 9, "light"),
    ],
)
def test_bad_lights_name_their_key(light, key):
    with pytest.raises(InputError) as e:
        scene(light=light)
    assert e.value.key == key and e.value.source == "lit.toml"


@pytest.mark.parametrize(
    "material,key",
    [
        ({"diffuse": [1.2, 0, 0]}, "material.diffuse[0]"),
        ({"ambient": 2.0}, "material.ambient"),
        ({"glossy": 1.0}, "material.glossy"),
    ],
)
def test_bad_materials_name_their_key(material, key):
    with pytest.raises(InputError) as e:
        scene(material=material)
    assert e.value.key == key


def test_material_without_light_is_refused_and_lights_enter_the_hash():
    raw = copy.deepcopy(BASE)
    del raw["light"]
    with pytest.raises(InputError) as e:
        S.from_dict(raw, source="lit.toml")
    assert e.value.key == "material"
    del raw["material"]
    plain = S.from_dict(raw, source="lit.toml")
    assert plain.lights == () and plain.material is None
    lit, brighter = scene(), scene(light=[{**BASE["light"][0], "intensity": 2.0}])
    assert len({plain.hash, lit.hash, brighter.hash}) == 3
    assert np.allclose(np.linalg.norm(lit.lights[0].to_light), 1.0)  # normalised at load


def closed_form_color(sc):
    """The sphere's shading from its closed-form hits, written out here (not lighting.shade)."""
    o, d = sc.camera.rays()
    t = ray_sphere(o, d, (0, 0, 0), 1.0)
    hit = np.isfinite(t)
    p = o + np.where(hit, t, 0)[..., None] * d
    n = p / np.linalg.norm(p, axis=-1, keepdims=True)
    m = sc.material
    kd = np.asarray(m.diffuse)
    rgb = np.broadcast_to(m.ambient * kd, p.shape).copy()
    for light in sc.lights:
        if light.type == "directional":
            l = np.broadcast_to(light.to_light, p.shape)
        else:
            l = light.position - p
            l = l / np.linalg.norm(l, axis=-1, keepdims=True)
        h = l - d
        h = h / np.linalg.norm(h, axis=-1, keepdims=True)
        ndl = np.sum(n * l, -1)
        spec = m.specular * np.maximum(np.sum(n * h, -1), 0) ** m.shininess
        rgb += light.intensity * np.where(
            (ndl > 0)[..., None], kd * ndl[..., None] + spec[..., None], 0
        )
    return hit, np.where(hit[..., None], np.clip(rgb, 0, 1), 0)


@pytest.mark.parametrize("method", ["sphere", "segment", "linear", "grid"])
def test_frames_are_shaded_like_the_closed_form(method):
    """Lambert + Blinn-Phong from two lights: each tracer's color against the closed form's (off
    the silhouette, where the masks differ) to the normals' error."""
    sc = scene()
    fr = sdfbench.render(sc, method, **({"res": 64, "iters": 20} if method == "grid" else {}))
    hit, want = closed_form_color(sc)
    got = fr.extra["color"]
    assert got.shape == want.shape and got.dtype == np.float32
    inner = hit & fr.hit
    from scipy.ndimage import binary_erosion

    inner &= binary_erosion(hit, iterations=2)
    assert np.abs(got[inner] - want[inner]).max() < 0.01
    assert np.all(got[~fr.hit] == 0)


@pytest.mark.parametrize("shininess", [23.0, 7.5])
def test_specular_exponents(shininess):
    """The kernels' pow of a whole shininess is a chain of squarings (23: odd bits and squares),
    other exponents call pow: both against the closed form's numpy power, to the normals' error."""
    raw = copy.deepcopy(BASE)
    raw["material"]["shininess"] = shininess
    sc = S.from_dict(raw, source="lit.toml")
    fr = sdfbench.render(sc, "sphere")
    hit, want = closed_form_color(sc)
    from scipy.ndimage import binary_erosion

    inner = hit & fr.hit & binary_erosion(hit, iterations=2)
    assert np.abs(fr.extra["color"][inner] - want[inner]).max() < 0.01


def test_shaded_comparison_scores_psnr_and_ssim():
    """The reference is shaded by the same code from its certified depth and true normals; PSNR and
    SSIM against it are high for a good tracer and drop for wrong normals."""
    sc = scene()
    ref = reference_frame(sc, 48)
    assert "color" in ref.extra
    fr = sdfbench.render(sc, "sphere")
    good = compare(fr, ref).to_dict()["color"]
    assert good["psnr"] > 40 and good["ssim"] > 0.98 and good["pixels"] > 1000
    bad = copy.deepcopy(fr)
    bad.normal[...] = bad.normal[:, ::-1]  # mirrored normals: the shading is wrong
    from sdfbench.scene import lighting

    bad.extra["color"] = lighting.shade_frame(sc, bad)
    worse = compare(bad, ref).to_dict()["color"]
    assert worse["psnr"] < good["psnr"] - 10 and worse["ssim"] < good["ssim"]
    plain = compare(
        sdfbench.render(sdfbench.load("scenes/sphere.toml"), "sphere", size=(16, 12)),
        reference_frame(sdfbench.load("scenes/sphere.toml"), 24, size=(16, 12)),
    ).to_dict()
    assert plain["color"] is None  # unlit scenes: no color, no color metrics


def test_color_png_is_srgb_encoded(tmp_path):
    from sdfbench.report.images import srgb8, write_frame_pngs

    assert srgb8(np.array([0.0, 0.0031308, 0.5, 1.0])).tolist() == [0, 10, 188, 255]
    fr = sdfbench.render(scene(), "sphere", size=(16, 12))
    paths = write_frame_pngs(fr, tmp_path, "lit")
    assert (tmp_path / "lit.color.png") in paths


PLATE = {
    "camera": {"eye": [0.0, 2.0, -3.5], "target": [0, 0.1, 0], "size": [64, 48], "fov_y": 40.0},
    "shape": {
        "type": "union",
        "children": [
            {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0]},
            {"type": "box", "half_size": [1.5, 0.05, 1.5], "center": [0, -0.05, 0]},
        ],
    },
    "light": [{"type": "directional", "to_light": [0.5, 1.0, 0.2]}],
}


def closed_form_shadows(sc, fr):
    """For the tracer's hits on the plate's top face (y = 0): whether the ray toward the light
    meets the sphere (closed form), and where that is decided well away from the boundary."""
    o, d = sc.camera.with_size(fr.depth.shape[::-1]).rays()
    p = o + np.where(fr.hit, fr.depth, 0)[..., None] * d
    top = (
        fr.hit & (np.abs(p[..., 1]) < 1e-3) & (np.abs(p[..., 0]) < 1.4) & (np.abs(p[..., 2]) < 1.4)
    )
    l = np.broadcast_to(np.asarray(sc.lights[0].to_light), p.shape)
    c = np.array([0, 0.5, 0])
    b = np.sum((p - c) * l, -1)
    disc = b * b - (np.sum((p - c) ** 2, -1) - 0.25)  # |p + s l - c|^2 = r^2, r = 0.5
    shadowed = (disc > 0) & (-b > 0)
    far_from_edge = np.abs(disc) > 0.02  # the boundary: tangent rays
    return top & far_from_edge, shadowed


@pytest.mark.parametrize(
    "method,kw",
    [
        ("sphere", {}),
        ("sphere", {"lanes": 16}),
        ("segment", {}),
        ("linear", {}),
        ("grid", {"res": 64, "iters": 20}),
        ("grid", {"res": 64, "iters": 20, "lanes": 16}),
    ],
)
def test_shadows_against_the_closed_form(method, kw):
    """The shadow of a sphere on a plate: every tracer's mask (the packet forms' shadow rays traced
    by their packet kernels; the grid's packet form by the scalar pass) against the closed-form
    ray-sphere test from its own hits, off the boundary."""
    sc = S.from_dict(copy.deepcopy(PLATE), source="plate.toml")
    fr = sdfbench.render(sc, method, **kw)
    sel, want = closed_form_shadows(sc, fr)
    got = fr.extra["shadow"][..., 0]
    assert sel.sum() > 800 and want[sel].sum() > 50
    # the grid's shadow rays march the grid, whose surface is about a voxel (0.05 here) off: its
    # boundary moves by that much, beyond the closed form's boundary band
    assert np.mean(got[sel] == want[sel].astype(np.uint8)) >= (0.99 if method == "grid" else 0.998)
    assert fr.meta["shadows"]["steps_mean"] > 0 and "shadow_ms" in fr.meta["timings"]
    # shadow rays count apart: the primary steps are those of the unlit scene
    raw = copy.deepcopy(PLATE)
    del raw["light"]
    plain = sdfbench.render(S.from_dict(raw, source="plate.toml"), method, **kw)
    assert np.array_equal(plain.steps, fr.steps) and "shadow" not in plain.extra
    # a shadowed hit is shaded by the ambient term alone
    m = sc.material
    dark = fr.hit & (got == 1)
    assert np.allclose(fr.extra["color"][dark], np.asarray(m.diffuse) * m.ambient, atol=1e-6)


def test_reference_shadows_against_the_closed_form():
    sc = S.from_dict(copy.deepcopy(PLATE), source="plate.toml")
    ref = reference_frame(sc, 96)
    sel, want = closed_form_shadows(sc, ref)
    assert np.mean(ref.extra["shadow"][..., 0][sel] == want[sel]) >= 0.998
    judged = ref.extra["shadow_judged"][..., 0]
    assert judged.sum() > 0.7 * ref.hit.sum() and not judged[~ref.hit].any()
    m = compare(sdfbench.render(sc, "sphere"), ref).to_dict()["shadow"]
    assert m["agreement"] >= 0.998 and m["acne"] == 0.0
    naive = compare(sdfbench.render(sc, "sphere", shadow_offset=0.0), ref).to_dict()["shadow"]
    assert naive["acne"] > 0.9  # from the hit itself every lit pixel shadows itself


TEXTURES = {
    "planar-checker": {"type": "planar", "axis": "y", "checker": {"scale": 6}},
    "triplanar-checker": {"type": "triplanar", "checker": {"scale": 5}},
    "planar-image": {"type": "planar", "axis": "z", "image": "textures/test-card.png"},
    "triplanar-image": {"type": "triplanar", "image": "textures/test-card.png"},
    "perlin": {"type": "perlin", "base_frequency": 3.0, "octaves": 5, "seed": 7},
    "perlin-until-pixel": {
        "type": "perlin",
        "base_frequency": 3.0,
        "octaves": 10,
        "until_pixel": True,
    },
}


def textured(name):
    raw = copy.deepcopy(BASE)
    raw["texture"] = TEXTURES[name]
    return S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))


@pytest.mark.parametrize("name", sorted(TEXTURES))
def test_texture_opencl_matches_numpy(name):
    """The texture pass (the generated scene_albedo, float32) against the numpy float64 albedo at
    the same hits and normals; checker squares may flip only where float32 floor disagrees."""
    from sdfbench.scene.evaluate import NumpyMath

    sc = textured(name)
    from sdfbench.trace import prepare

    tr = prepare(sc, "sphere")
    fr = tr.run()
    got = tr.passes["texture"].read(tr.rt)["albedo"]
    o, d = sc.camera.rays()
    p = o + np.where(fr.hit, fr.depth, 0)[..., None] * d
    n = fr.normal.astype(float)
    from sdfbench.truth.reference import footprint

    fp = footprint(sc, fr.depth[fr.hit].astype(float), fr.depth.shape[0])
    want = np.stack(
        np.broadcast_arrays(
            *sc.texture.albedo(
                NumpyMath,
                *sc.bounds,
                *np.moveaxis(p[fr.hit], -1, 0),
                *np.moveaxis(n[fr.hit], -1, 0),
                fp,
            )
        ),
        -1,
    )
    err = np.abs(got[fr.hit] - want).max(-1)
    close = err < 2e-3
    if sc.texture.type == "perlin":  # where float32 and float64 floor pick different lattice cells
        from sdfbench.scene.textures import lattice_disagreements

        print(
            "lattice disagreements",
            int(lattice_disagreements(sc.texture, p[fr.hit], fp).sum()),
            "of",
            close.size,
        )
        close |= lattice_disagreements(sc.texture, p[fr.hit], fp)
    assert close.mean() >= 0.99, f"{(~close).sum()} of {close.size} hits differ"
    assert np.all(got[~fr.hit] == 0)


def test_image_texture_is_not_mirrored():
    """The test card's red bar is its top row (v = 0) and its blue bar its left column (u = 0):
    planar along z maps u to x and v to y over the bounds, so the lowest y of the bounds reads red."""
    from sdfbench.scene.evaluate import NumpyMath

    sc = textured("planar-image")
    lo, hi = sc.bounds
    at = lambda fx, fy: np.array(
        sc.texture.albedo(
            NumpyMath,
            lo,
            hi,
            lo[0] + fx * (hi[0] - lo[0]),
            lo[1] + fy * (hi[1] - lo[1]),
            0.0,
            0.0,
            0.0,
            1.0,
        )
    ).ravel()
    red, blue = at(0.5, 0.02), at(0.01, 0.5)
    assert red[0] > 0.5 > red[2] and blue[2] > 0.5 > blue[0]
    green = at(0.75, 0.3)  # the top-right quadrant
    assert green[1] > green[0] and green[1] > green[2]


@pytest.mark.parametrize(
    "texture,key",
    [
        ({"type": "mosaic", "checker": {"scale": 2}}, "texture.type"),
        ({"type": "particle", "checker": {"scale": 2}}, "texture.helper"),
        (
            {
                "type": "particle",
                "checker": {"scale": 2},
                "precompute": "yes",
                "helper": {"type": "sphere", "radius": 1.0},
            },
            "texture.precompute",
        ),
        ({"type": "perlin", "octaves": 40}, "texture.octaves"),
        ({"type": "perlin", "checker": {"scale": 2}}, "texture.checker"),
        ({"type": "planar"}, "texture"),
        ({"type": "planar", "checker": {"scale": 2}, "image": "x.png"}, "texture"),
        ({"type": "triplanar", "axis": "x", "checker": {"scale": 2}}, "texture.axis"),
        ({"type": "planar", "image": "missing.png"}, "texture.image"),
        ({"type": "planar", "checker": {"scale": 0}}, "texture.checker.scale"),
    ],
)
def test_bad_textures_name_their_key(texture, key):
    raw = copy.deepcopy(BASE)
    raw["texture"] = texture
    with pytest.raises(InputError) as e:
        S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))
    assert e.value.key == key


def test_textured_reference_and_hash():
    sc = textured("triplanar-image")
    ref = reference_frame(sc, 48)
    m = compare(sdfbench.render(sc, "sphere"), ref).to_dict()["color"]
    assert m["psnr"] > 40 and m["ssim"] > 0.98
    assert textured("triplanar-image").hash != textured("triplanar-checker").hash != scene().hash


def test_perlin_octaves_fade_in_with_the_footprint():
    """until_pixel: octave o counts fully while its wavelength 1 / (f 2^o) is at least the
    footprint, fades in by its fraction, and the weights change continuously with t."""
    from sdfbench.scene.evaluate import NumpyMath
    from sdfbench.scene.textures import Texture

    tex = Texture(type="perlin", base_frequency=2.0, octaves=10, until_pixel=True)
    fp = np.geomspace(1e-3, 0.5, 2000)
    w = np.stack([np.broadcast_to(v, fp.shape) for v in tex.octave_weights(NumpyMath, fp)], -1)
    full = w / (0.5 ** np.arange(10))
    wavelength = 1 / (2.0 * 2.0 ** np.arange(10))
    assert np.all(full[wavelength[None] >= fp[:, None]] == 1.0)
    assert np.all(full[wavelength[None] <= fp[:, None] / 2] == 0.0)
    assert np.abs(np.diff(w, axis=0)).max() < 0.01  # no jump between neighbouring footprints
    assert full.sum(-1)[0] > full.sum(-1)[-1]  # nearer hits (smaller footprints) get more octaves


def test_node_textures_follow_the_child_that_decides_f():
    """Per-node textures: a union of two spheres, each with its own checker, over a scene-wide
    image: every hit takes the texture of the sphere it lies on (the smaller f), in OpenCL as in
    numpy; a morph blends its children's by the weight."""
    from sdfbench.scene.evaluate import NumpyMath
    from sdfbench.trace import prepare

    a = {
        "type": "sphere",
        "radius": 0.6,
        "center": [-0.5, 0, 0],
        "texture": {"type": "planar", "axis": "z", "checker": {"scale": 4}},
    }
    b = {
        "type": "sphere",
        "radius": 0.6,
        "center": [0.5, 0, 0],
        "texture": {"type": "triplanar", "checker": {"scale": 9}},
    }
    raw = copy.deepcopy(BASE)
    raw["shape"] = {"type": "union", "children": [a, b]}
    raw["texture"] = {"type": "planar", "axis": "y", "image": "textures/test-card.png"}
    sc = S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))
    assert sc.textured and sc.shape.textured
    tr = prepare(sc, "sphere")
    fr = tr.run()
    got = tr.passes["texture"].read(tr.rt)["albedo"][fr.hit]
    o, d = sc.camera.rays()
    p = (o + np.where(fr.hit, fr.depth, 0)[..., None] * d)[fr.hit]
    n = fr.normal[fr.hit].astype(float)
    fp = np.full(len(p), 1e-3)
    own = [
        sc.shape.children[i].texture.albedo(NumpyMath, *sc.bounds, *p.T, *n.T, fp) for i in (0, 1)
    ]
    own = [np.stack(np.broadcast_arrays(*c), -1) for c in own]
    left = np.linalg.norm(p - [-0.5, 0, 0], axis=-1) < np.linalg.norm(p - [0.5, 0, 0], axis=-1)
    want = np.where(left[:, None], own[0], own[1])
    assert np.mean(np.abs(got - want).max(-1) < 1e-3) > 0.99
    # morph: (1 - w) A + w B of the children's albedo, whatever their f
    raw["shape"] = {"type": "morph", "weight": 0.3, "children": [a, b]}
    sc = S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))
    q = np.array([[0.0, 0.2, -0.4]])
    mixed = sc.shape.albedo(
        NumpyMath,
        tuple(q.T),
        tuple(q.T),
        (np.zeros(1), np.zeros(1), -np.ones(1)),
        np.ones(1),
        tuple(sc.bounds),
        sc.texture,
    )
    parts = [
        np.ravel(
            sc.shape.children[i].texture.albedo(NumpyMath, *sc.bounds, *q.T, 0.0, 0.0, -1.0, 1.0)
        )
        for i in (0, 1)
    ]
    assert np.allclose(np.ravel(mixed), 0.7 * parts[0] + 0.3 * parts[1])
    # a node's texture needs lights like the scene's
    del raw["light"], raw["material"], raw["texture"]
    with pytest.raises(InputError) as e:
        S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))
    assert e.value.key == "shape.children[0].texture"


PARTICLE = {
    "camera": {"eye": [0.0, 1.2, -2.6], "target": [0, 0.1, 0], "size": [48, 36], "fov_y": 40.0},
    "shape": {
        "type": "blobs",
        "threshold": 0.3,
        "radius": 0.45,
        "centers": [
            [-0.5, 0.0, 0.0],
            [0.0, 0.25, 0.1],
            [0.5, 0.0, 0.0],
            [0.0, -0.3, -0.2],
            [0.2, 0.5, 0.3],
        ],
    },
    "light": [{"type": "directional", "to_light": [0.3, 1.0, -0.5]}],
    "texture": {
        "type": "particle",
        "image": "textures/test-card.png",
        "helper": {"type": "sphere", "center": [0, 0.1, 0], "radius": 0.45},
        "res": 24,
    },
}


def test_particle_flow_is_radial_on_a_sphere():
    """For a sphere's f, grad f is radial: the flow from any point reaches the concentric helper
    at its radial projection (the closed form), from inside and from outside the helper."""
    from sdfbench.scene.textures import particle_flow

    f = lambda p: np.linalg.norm(p - [0.1, 0.0, 0.0], axis=-1) - 0.5
    rng = np.random.default_rng(3)
    p = rng.normal(size=(200, 3))
    p = [0.1, 0, 0] + p / np.linalg.norm(p, axis=-1, keepdims=True) * rng.uniform(
        0.2, 1.5, (200, 1)
    )
    q, fb = particle_flow(f, p, (0.1, 0.0, 0.0), 0.8)
    want = [0.1, 0, 0] + 0.8 * (p - [0.1, 0, 0]) / np.linalg.norm(
        p - [0.1, 0, 0], axis=-1, keepdims=True
    )
    assert not fb.any() and np.abs(q - want).max() < 1e-6


def test_device_flow_matches_the_numpy_flow():
    """particle.cl's flow (double on this device) takes numpy's steps: the same fallbacks, and helper
    points to 1e-9 (measured 2e-11) from points inside and outside the helper; where the field goes
    flat (outside every blob's support) the last position, and so the nearest helper point, may be
    one rounding of the threshold test apart (measured 5e-6)."""
    from sdfbench.scene.textures import particle_flow
    from sdfbench.trace import particle, runtime

    sc = S.from_dict(copy.deepcopy(PARTICLE), source="particle.toml", base_dir=str(ROOT / "scenes"))
    rng = np.random.default_rng(5)
    p = rng.uniform(-0.7, 0.7, (600, 3))
    rt = runtime.runtime()
    qd, fd = particle.device_flow(sc, p, rt)
    qn, fn = particle_flow(sc.f, p, *sc.texture.helper)
    assert 50 < fn.sum() < 550 and np.array_equal(fd, fn)
    err = np.abs(qd - qn).max(-1)
    assert err[~fn].max() < 1e-9 and err[fn].max() < 1e-4


def test_particle_texture_channels_against_the_exact_flow():
    """The method's channels (the helper point, trilinear) against the exact flow at the
    reference's hits: the tracers' uv error in texels falls and the shaded comparison improves with
    the channels' resolution; the texture pass reads the channels as numpy does; fallbacks are
    flagged where a sample read fell back."""
    from sdfbench.scene.evaluate import NumpyMath
    from sdfbench.trace import particle, prepare

    raw = copy.deepcopy(PARTICLE)
    scores = []
    for res in (16, 40):
        raw["texture"]["res"] = res
        sc = S.from_dict(raw, source="particle.toml", base_dir=str(ROOT / "scenes"))
        ref = reference_frame(sc, 64)
        assert 0 < ref.extra["uv_fallback"].sum() < ref.hit.sum() and ref.meta["uv_texels"] == [
            64,
            32,
        ]
        tr = prepare(sc, "sphere")
        fr = tr.run()
        m = compare(fr, ref).to_dict()
        assert (
            m["uv"]["pixels"] > 40 and m["uv"]["fallback_test"] >= m["uv"]["fallback_reference"] > 0
        )
        scores.append((m["color"]["psnr"], m["uv"]["texels"]["p50"]))
    assert scores[1][0] > scores[0][0] + 1.0 and scores[1][1] < 0.5 * scores[0][1], scores
    got = tr.passes["texture"].read(tr.rt)["albedo"][fr.hit]
    o, d = sc.camera.rays()
    p = (o + np.where(fr.hit, fr.depth, 0)[..., None] * d)[fr.hit]
    tex = particle.with_channels(sc, tr.rt).texture
    want = np.stack(np.broadcast_arrays(*tex.albedo(NumpyMath, *sc.bounds, *p.T, 0, 0, 0, 1.0)), -1)
    assert np.mean(np.abs(got - want).max(-1) < 2e-3) > 0.99


def test_a_texture_grid_with_no_surface_cell_flows_nothing(scenes):
    """Res 8 on the bundled animal: no cell of the channels' grid holds the surface (its blobs fall
    between samples), so no sample is flowed (an empty flow on the device, which OpenCL 1.2 cannot
    launch: it failed with INVALID_BUFFER_SIZE) and every sample holds its nearest helper point.
    The frame renders, with uv at every hit (the packet tracers read the channels the same way)."""
    from dataclasses import replace

    from sdfbench.trace import particle, runtime

    sc = scenes["textured-particle"]
    sc = replace(sc, texture=replace(sc.texture, res=8))
    assert particle.with_channels(sc, runtime.runtime()).texture.channels.flowed == 0
    fr = sdfbench.render(sc, "sphere", size=(32, 24))
    assert fr.hit.sum() > 200 and np.isfinite(fr.extra["uv"][fr.hit]).all()
    assert not fr.extra["uv_fallback"].any()


def test_particle_flow_per_pixel_in_the_tracers():
    """precompute = false: the texture pass follows the flow itself at each hit (float32 here), so
    its uv meets the reference's exact flow within a quarter texel at p99 (measured 0.1: the flow
    starts from the tracer's own hit, not the certified point), far closer than res-16 channels,
    and its fallbacks are the reference's own (up to the pixels whose hit differs)."""
    raw = copy.deepcopy(PARTICLE)
    raw["texture"].update(res=16, precompute=False)
    sc = S.from_dict(raw, source="particle.toml", base_dir=str(ROOT / "scenes"))
    ref = reference_frame(sc, 64)
    fr = sdfbench.render(sc, "sphere")
    m = compare(fr, ref).to_dict()["uv"]
    assert m["texels"]["p99"] < 0.25, m
    both = fr.hit & ref.hit
    assert np.mean(fr.extra["uv_fallback"][both] == ref.extra["uv_fallback"][both]) > 0.99
    raw["texture"]["precompute"] = True
    fr = sdfbench.render(
        S.from_dict(raw, source="particle.toml", base_dir=str(ROOT / "scenes")), "sphere"
    )
    ref.meta["scene_hash"] = fr.meta[
        "scene_hash"
    ]  # the same exact flow: the reference has no channels
    pre = compare(fr, ref).to_dict()["uv"]
    assert pre["texels"]["p50"] > 5 * m["texels"]["p50"], (pre, m)


def test_planar_uv_from_the_tracers():
    """A planar texture's uv: the tracers' (float32, at their hits) against the closed form at the
    reference's certified points, to a small fraction of a texel; no uv_fallback (no flow)."""
    raw = copy.deepcopy(BASE)
    raw["texture"] = {"type": "planar", "axis": "z", "image": "textures/test-card.png"}
    sc = S.from_dict(raw, source="lit.toml", base_dir=str(ROOT / "scenes"))
    fr, ref = sdfbench.render(sc, "sphere"), reference_frame(sc, 64)
    m = compare(fr, ref).to_dict()["uv"]
    assert m["pixels"] > 500 and m["texels"]["p99"] < 0.05 and "uv_fallback" not in fr.extra


@pytest.mark.parametrize("method,kw", [("sphere", {}), ("segment", {})])
def test_packet_shadows_match_the_scalar_pass(method, kw):
    """On blobs lit by a directional and a point light, the packet forms' shadow rays (their
    primary packet kernel on a ray buffer of shadow rays) give the scalar pass's mask; sphere and
    segment tracing count the same evaluations (the packet kernel does not count its normals)."""
    raw = copy.deepcopy(PARTICLE)
    del raw["texture"]
    raw["light"].append({"type": "point", "position": [-1.5, 1.5, -1.0]})
    sc = S.from_dict(raw, source="blobs.toml")
    a, b = (
        sdfbench.render(sc, method, size=(96, 72), **kw),
        sdfbench.render(sc, method, size=(96, 72), lanes=16, **kw),
    )
    both = a.hit & b.hit
    assert both.sum() > 1500 and np.mean(a.extra["shadow"][both] == b.extra["shadow"][both]) > 0.995
    assert 0 < b.meta["shadows"]["shadow"] and b.meta["shadows"]["lit"] > 0
    assert (
        abs(a.meta["shadows"]["steps_mean"] - b.meta["shadows"]["steps_mean"])
        < 0.02 * a.meta["shadows"]["steps_mean"]
    )


def test_shadow_pass_in_double_and_with_the_image_sampler():
    """The pass runs in double precision too, and the grid's image sampler gets its shadows from
    a buffer of the same grid: the same masks as float and as the buffer sampler."""
    sc = S.from_dict(copy.deepcopy(PLATE), source="plate.toml")
    f32, f64 = sdfbench.render(sc, "sphere"), sdfbench.render(sc, "sphere", precision="double")
    both = f32.hit & f64.hit
    assert np.mean(f32.extra["shadow"][both] == f64.extra["shadow"][both]) > 0.995
    buf = sdfbench.render(sc, "grid", res=64, iters=20)
    img = sdfbench.render(sc, "grid", res=64, iters=20, sampler="image")
    both = buf.hit & img.hit
    assert (
        both.sum() > 1000 and np.mean(buf.extra["shadow"][both] == img.extra["shadow"][both]) > 0.99
    )


def test_grid_file_holds_the_particle_channels(tmp_path):
    """A particle-textured scene's distance grid file carries the method's channels: the helper
    point and the fallback flag (float32 (nx, ny, nz, 4)), named in meta; each point lies on the
    helper sphere, and the flag is 0 or 1 and set for some samples (outside every blob's support)."""
    import json

    from sdfbench.cli.main import main

    p = tmp_path / "particle.toml"
    import tomli_w

    raw = copy.deepcopy(PARTICLE)
    raw["texture"]["image"] = str(ROOT / "scenes" / "textures" / "test-card.png")
    p.write_text(tomli_w.dumps(raw))
    out = tmp_path / "g.npz"
    assert main(["grid", str(p), "--res", "20", "--out", str(out)]) == 0
    z = np.load(out, allow_pickle=False)
    meta = json.loads(str(z["meta"][()]))
    assert meta["channels"] == ["helper_x", "helper_y", "helper_z", "fallback"]
    ch = z["channels"]
    assert ch.dtype == np.float32 and ch.shape == z["distance"].shape + (4,)
    r = np.linalg.norm(ch[..., :3].astype(float) - [0, 0.1, 0], axis=-1)
    assert np.allclose(r, 0.45, atol=1e-5)
    assert np.isin(ch[..., 3], (0, 1)).all() and 0 < ch[..., 3].sum() < ch[..., 3].size


def test_report_shows_uv_error_and_fallbacks():
    """The report's uv images: the error heatmap is dark at zero error, bright at the top of its
    scale, cyan where either frame fell back, grey off the common hits; the reference's fallback
    mask is cyan exactly at its fallbacks."""
    from sdfbench.frame import Frame
    from sdfbench.report.images import FALLBACK_COLOUR, fallback_rgb, uv_error_rgb

    H, W = 2, 3

    def frame(uv, fb, hit):
        f = Frame(
            depth=np.where(hit, 1.0, np.inf).astype(np.float32),
            status=np.where(hit, 1, 0).astype(np.uint8),
            normal=np.zeros((H, W, 3), np.float32),
            steps=np.ones((H, W), np.int32),
            extra={"uv": np.asarray(uv, np.float32), "uv_fallback": np.asarray(fb)},
            meta={"uv_texels": [10, 10]},
        )
        return f

    hit = np.array([[1, 1, 1], [1, 1, 0]], bool)
    ref = frame(np.zeros((H, W, 2)), np.zeros((H, W), bool), hit)
    uv = np.zeros((H, W, 2))
    uv[0, 1] = (0.95, 0.0)  # 0.05 the short way round u's seam: half a texel
    uv[0, 2] = (0.0, 0.5)  # 5 texels: above the scale's top
    fb = np.zeros((H, W), bool)
    fb[1, 0] = True
    rgb = uv_error_rgb(frame(uv, fb, hit), ref, 1.0)
    assert rgb[0, 0].sum() < 30 and 30 < rgb[0, 1].sum() < rgb[0, 2].sum()
    assert tuple(rgb[1, 0]) == FALLBACK_COLOUR and tuple(rgb[1, 2]) == (32, 32, 32)
    mask = fallback_rgb(frame(uv, fb, hit))
    assert tuple(mask[1, 0]) == FALLBACK_COLOUR and tuple(mask[0, 0]) != FALLBACK_COLOUR


SPHERE_ON_PLANE = {
    "name": "sphere-on-plane",
    "camera": {"eye": [0.0, 3.0, -4.0], "target": [0.0, -0.4, 0.0], "size": [120, 90]},
    "bounds": {"min": [-4.0, -0.8, -4.0], "max": [4.0, 1.0, 4.0]},
    "shape": {
        "type": "union",
        "children": [
            {"type": "sphere", "radius": 0.6},
            {"type": "plane", "normal": [0.0, 1.0, 0.0], "offset": -0.6},
        ],
    },
    "light": [{"type": "directional", "to_light": [0.819, 0.574, 0.0]}],  # 35 degrees up
    "material": {"diffuse": [0.8, 0.8, 0.8], "ambient": 0.1},
}


@pytest.fixture(scope="module")
def sphere_on_plane():
    sc = S.from_dict(copy.deepcopy(SPHERE_ON_PLANE), source="sphere-on-plane.toml")
    return sc, reference_frame(sc, 96, size=(120, 90))


@pytest.mark.parametrize(
    "method,kw",
    [
        ("grid", {"res": 64}),
        ("grid", {"res": 64, "lanes": 16}),
        ("grid", {"res": 64, "iters": 60}),
        ("sphere", {}),
        ("segment", {"lanes": 16}),
        ("linear", {"max_steps": 1024}),
        ("linear", {}),
    ],
)
def test_a_shadow_ray_that_gives_up_is_never_lit(sphere_on_plane, method, kw):
    """A sphere resting on a plane, the light 35 degrees up, the grid at res 64 (h 0.14): the far
    part of the cast shadow is 9 voxels and more from the sphere along the shadow rays.  Before,
    the grid's shadow probes were spaced from the previous probe (1.5, 3, 4.5, 6 h), stepped over
    the sphere and called 34 of 8,455 judged plane pixels lit here (at 42 degrees and 200x150, 25
    of 23,946; --iters 60 changed nothing).  A shadow ray is lit only where it reached the light
    or left the bounds; every method here must call no shadowed pixel lit."""
    sc, ref = sphere_on_plane
    fr = sdfbench.render(sc, method, **kw)
    sh = compare(fr, ref).get("shadow")
    assert sh["judged"] > 4000
    assert sh["false_lit"] == 0, sh
    if kw or method != "linear":
        assert sh["disagreement"] <= 0.001, sh
    else:  # linear's 256 steps of 0.01 end short of the bounds: it gives up, and says so
        assert sh["undecided"] > 1000 and sh["disagreement"] > 0.1, sh
