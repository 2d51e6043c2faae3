"""The particle-based projection precomputed into channels (the method) against the exact flow per
pixel (float64, the reference's), at channel resolutions 64, 128 and 256, on the bundled
textured-particle scene at its golden size: the tracers' uv (sphere tracing, the texture pass
reading the channels) against the reference's, in texels of the test card (64 x 32), p50 and p99,
over the pixels hit in both where neither fell back; the per-pixel flow in the texture pass
(precompute = false, float32) beside them; the channels' build time on the device and how many of
their samples fell back; and where the worst pixels (above each row's p99) lie: on the u seam
(within a texel of u = 0), at a pole (within two texels of v = 0 or 1), where the projection
stretches (the reference's uv moves by more than 2 texels to the next pixel: the blends between
blobs), or elsewhere.

    python tools/particle_uv.py [--res 64 128 256] [--scene scenes/textured-particle.toml]
"""

import argparse
import tomllib
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench.bench.timing import timed
from sdfbench.compare.metrics import uv_metrics
from sdfbench.scene import model as S
from sdfbench.trace import particle, runtime
from sdfbench.truth.golden import load_golden

ROOT = Path(__file__).resolve().parents[1]


def where_worst(fr, ref, m):
    """Fractions of the pixels above the p99 texel error: seam, pole, stretched, elsewhere."""
    w, h = ref.meta["uv_texels"]
    a, b = fr.extra["uv"].astype(float), ref.extra["uv"].astype(float)
    d = np.abs(a - b)
    d[..., 0] = np.minimum(d[..., 0], 1 - d[..., 0])
    err = np.maximum(d[..., 0] * w, d[..., 1] * h)
    worst = m & (err > np.percentile(err[m], 99))
    u, v = b[..., 0], b[..., 1]
    seam = np.minimum(u, 1 - u) * w < 1
    pole = np.minimum(v, 1 - v) * h < 2
    du = np.zeros(u.shape)
    for axis in (0, 1):
        g = np.abs(np.diff(b, axis=axis))
        g[..., 0] = np.minimum(g[..., 0], 1 - g[..., 0])
        g = np.maximum(g[..., 0] * w, g[..., 1] * h)
        pad = [(0, 1) if i == axis else (0, 0) for i in range(2)]
        du = np.maximum(du, np.pad(g, pad))
    stretched = du > 2
    n = max(int(worst.sum()), 1)
    groups = {"seam": seam, "pole": pole & ~seam, "stretched": stretched & ~seam & ~pole}
    out = {k: np.sum(worst & g) / n for k, g in groups.items()}
    out["elsewhere"] = 1 - sum(out.values())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "textured-particle.toml"))
    a = ap.parse_args()
    path = Path(a.scene)
    raw = tomllib.loads(path.read_text())
    raw.pop("expect", None)
    base = sdfbench.load(path)
    ref = load_golden(base)
    size = tuple(ref.meta["size"])
    rt = runtime.runtime()
    print(
        f"{base.name} at {size[0]}x{size[1]} on {rt.name}; the reference's flow fell back at "
        f"{int(ref.extra['uv_fallback'][ref.hit].sum())} of {int(ref.hit.sum())} hits\n"
    )
    print(
        "| channels | build s (device) | flowed samples (fallback) | pixels compared | test fallback pixels | "
        "texels p50 / p99 / max | worst 1%: seam / pole / stretched / elsewhere |"
    )
    print("|---|---|---|---|---|---|---|")
    for res in a.res + [None]:
        r = {
            **raw,
            "texture": {**raw["texture"], **({"res": res} if res else {"precompute": False})},
        }
        sc = S.from_dict(r, source=str(path), base_dir=str(path.parent))
        build, ch = "-", None
        if res:
            ms, textured = timed(particle.with_channels, sc, rt)
            ch, build = textured.texture.channels, f"{ms / 1e3:.2f}"
        fr = sdfbench.render(sc, "sphere", size=size)
        both = fr.hit & ref.hit
        m = uv_metrics(fr, ref, both)
        mask = both & ~fr.extra["uv_fallback"] & ~ref.extra["uv_fallback"]
        ww = where_worst(fr, ref, mask)
        t = m["texels"]
        print(
            f"| {res or 'none: the flow per pixel'} | {build} | {f'{ch.flowed} ({ch.fallback})' if ch else '-'} | "
            f"{m['pixels']} | {m['fallback_test']} | {t['p50']:.3g} / {t['p99']:.3g} / {t['max']:.3g} | "
            + " / ".join(f"{100 * ww[k]:.0f}%" for k in ("seam", "pole", "stretched", "elsewhere"))
            + " |",
            flush=True,
        )


if __name__ == "__main__":
    main()
