"""PNG images of frames for people: depth with a colour scale, normals as RGB, step counts."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .. import fileio, plots
from ..frame import BUDGET, INSIDE, INVALID, Frame

STATUS_COLOURS = {BUDGET: (255, 170, 0), INSIDE: (160, 0, 255), INVALID: (255, 0, 80)}


def _figure_png(img, *, cmap, label, vmin=None, vmax=None, log=False, title="") -> bytes:
    plt = plots.pyplot()
    from matplotlib.colors import LogNorm

    H, W = img.shape[:2]
    fig, ax = plt.subplots(figsize=(max(3.0, W / 100 + 1.2), max(2.4, H / 100 + 0.4)), dpi=100)
    norm = LogNorm(vmin=vmin, vmax=vmax) if log else None
    cm = plt.get_cmap(cmap).with_extremes(bad="#202020")
    im = ax.imshow(
        np.ma.masked_invalid(img),
        cmap=cm,
        norm=norm,
        vmin=None if log else vmin,
        vmax=None if log else vmax,
        interpolation="nearest",
    )
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03).set_label(label, fontsize=8)
    return plots.png(fig)


def depth_png(frame: Frame, title="depth") -> bytes:
    d = np.where(frame.hit, frame.depth, np.nan)
    return _figure_png(d, cmap="viridis_r", label="t (scene units)", title=title)


def steps_png(frame: Frame, title="steps") -> bytes:
    s = np.where(frame.steps > 0, frame.steps.astype(float), np.nan)
    vmax = float(np.nanmax(s)) if np.isfinite(s).any() else 1.0
    return _figure_png(
        s,
        cmap="magma",
        label="evaluations per ray",
        vmin=1,
        vmax=max(vmax, 2),
        log=True,
        title=title,
    )


def error_png(err: np.ndarray, label: str, title: str = "", vmax=None) -> bytes:
    """Heatmap of a per-pixel error (nan where undefined)."""
    if vmax is None:
        fin = err[np.isfinite(err)]
        vmax = float(np.percentile(fin, 99.5)) if fin.size else 1.0
    return _figure_png(err, cmap="inferno", label=label, vmin=0, vmax=max(vmax, 1e-12), title=title)


def normal_rgb(frame: Frame) -> np.ndarray:
    """(H, W, 3) uint8: normals mapped [-1, 1] -> [0, 255]; status classes in their colours."""
    rgb = np.where(frame.hit[..., None], (frame.normal * 0.5 + 0.5) * 255, 32).astype(np.uint8)
    for st, c in STATUS_COLOURS.items():
        rgb[frame.status == st] = c
    return rgb


def rgb_png(rgb: np.ndarray, *, lossy: bool = False) -> bytes:
    """PNG of (H, W, 3) uint8 `rgb`: an indexed (palette) PNG, exact, where it holds at most 256
    colours (the heatmaps, masks and status maps: half the bytes of RGB); else RGB, or with `lossy`
    (the report's normal and shaded images) 256 colours by Pillow's fast octree, undithered (as
    small as median cut's and many times faster; the report's numbers come from the frames, never
    from its images)."""
    from PIL import Image

    rgb = np.ascontiguousarray(rgb, np.uint8)
    packed = (
        (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8) | rgb[..., 2]
    )
    colours, index = np.unique(packed, return_inverse=True)
    if len(colours) <= 256:
        palette = np.stack([colours >> 16, colours >> 8, colours], -1).astype(np.uint8)
        return indexed_png(index.reshape(packed.shape), palette)
    im = Image.fromarray(rgb)
    if lossy:
        im = im.quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    buf = io.BytesIO()
    im.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def indexed_png(index: np.ndarray, palette: np.ndarray) -> bytes:
    """PNG of (H, W) integer `index` into `palette` ((n <= 256, 3) uint8): an indexed PNG."""
    from PIL import Image

    im = Image.fromarray(np.asarray(index, np.uint8), "P")
    im.putpalette(np.asarray(palette, np.uint8).ravel().tobytes())
    buf = io.BytesIO()
    im.save(buf, format="PNG", optimize=True)  # zlib's level 9: 10% smaller, few ms a frame
    return buf.getvalue()


def srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear RGB in [0, 1] -> 8-bit sRGB (IEC 61966-2-1's transfer function): PNG viewers show
    sRGB, so a shaded frame's linear `color` is gamma-encoded for its PNG and only there."""
    x = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.round(s * 255).astype(np.uint8)


def write_frame_pngs(frame: Frame, folder: str | Path, stem: str) -> list[Path]:
    """depth, normal and steps PNGs of a frame into `folder` (atomic writes), and `color`
    (sRGB-encoded from linear) for a shaded frame."""
    folder = Path(folder)
    out = []
    kinds = [("depth", depth_png(frame, f"{stem}: depth")), ("normal", rgb_png(normal_rgb(frame)))]
    if (
        frame.steps.any()
    ):  # a frame without step counts (a mesh reference, a foreign frame) gets none
        kinds.append(("steps", steps_png(frame, f"{stem}: steps")))
    if "color" in frame.extra:
        kinds.append(("color", rgb_png(srgb8(frame.extra["color"]))))
    for kind, data in kinds:
        p = folder / f"{stem}.{kind}.png"
        fileio.write_bytes(p, data)
        out.append(p)
    return out


def colormap_png(
    values: np.ndarray, cmap: str, vmin: float, vmax: float, *, log: bool = False
) -> bytes:
    """Fast heatmap PNG (no figure): nan pixels dark grey.  The report draws the colour bar."""
    import matplotlib

    v = np.asarray(values, float)
    if log:
        v = np.log10(np.maximum(v, vmin))
        vmin, vmax = np.log10(vmin), np.log10(vmax)
    t = np.clip((v - vmin) / max(vmax - vmin, 1e-300), 0, 1)
    rgb = (matplotlib.colormaps[cmap](np.nan_to_num(t))[..., :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(v)] = (32, 32, 32)
    return rgb_png(rgb)  # indexed: at most 257 colours, and fewer are used (a colour-ordered
    # palette compressed the error heatmaps a third better than one in level order)


FALLBACK_COLOUR = (0, 220, 220)  # uv from the nearest helper point: the particle flow fell back


def fallback_rgb(frame: Frame) -> np.ndarray:
    """(H, W, 3) uint8: the frame's hits grey, its uv_fallback pixels cyan."""
    rgb = np.full(frame.shape + (3,), 24, np.uint8)
    rgb[frame.hit] = (110, 110, 110)
    rgb[frame.hit & frame.extra["uv_fallback"]] = FALLBACK_COLOUR
    return rgb


def uv_error_rgb(test: Frame, ref: Frame, vmax: float) -> np.ndarray:
    """(H, W, 3) uint8: the uv error in texels of the reference's texture (meta uv_texels; u the
    shorter way round) on the pixels hit in both, inferno from 0 to vmax; cyan where either frame
    fell back (`uv_fallback`), dark grey off the common hits."""
    import matplotlib

    both = test.hit & ref.hit
    d = np.abs(test.extra["uv"].astype(np.float64) - ref.extra["uv"])
    d[..., 0] = np.minimum(d[..., 0], 1.0 - d[..., 0])
    w, h = ref.meta.get("uv_texels") or (1, 1)
    err = np.maximum(d[..., 0] * w, d[..., 1] * h)
    rgb = (matplotlib.colormaps["inferno"](np.clip(err / vmax, 0, 1))[..., :3] * 255).astype(
        np.uint8
    )
    rgb[~both] = (32, 32, 32)
    fb = np.zeros(test.shape, bool)
    for f in (test, ref):
        fb |= f.extra.get("uv_fallback", np.zeros(test.shape, bool))
    rgb[both & fb] = FALLBACK_COLOUR
    return rgb


MASK_COLOURS = {"both": (150, 150, 150), "false_hit": (230, 40, 40), "false_miss": (40, 110, 240)}


def mask_overlay(test: Frame, ref: Frame) -> np.ndarray:
    """(H, W, 3) uint8: agreement grey, false hits red, false misses blue; then the test's
    BUDGET, INSIDE and INVALID pixels in their status colours (drawn last: they explain misses)."""
    rgb = np.full(test.shape + (3,), 24, np.uint8)
    rgb[test.hit & ref.hit] = MASK_COLOURS["both"]
    rgb[test.hit & ~ref.hit] = MASK_COLOURS["false_hit"]
    rgb[~test.hit & ref.hit] = MASK_COLOURS["false_miss"]
    for st, c in STATUS_COLOURS.items():
        rgb[test.status == st] = c
    return rgb
