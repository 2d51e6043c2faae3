"""The shaded comparison of every tracer on the bundled lit scenes at their golden size, against
their golden (certified, shaded) references: PSNR and SSIM of `color`, shadow agreement with
Embree's occlusion rays, acne and undecided shadow rays, and for a uv texture the uv error in
texels (`sdfbench compare`'s metrics, one row per scene and configuration).

    python benchmarks/shading_table.py [SCENE ...]
"""

import sys
import warnings
from pathlib import Path

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.truth.golden import load_golden

ROOT = Path(__file__).resolve().parents[1]
SCENES = [
    "textured-spheres",
    "textured-planar",
    "textured-blobs",
    "textured-particle",
    "textured-morph",
]
CONFIGS = [
    ("sphere", {}),
    ("sphere", {"lanes": 16}),
    ("relaxed", {}),
    ("segment", {}),
    ("segment", {"lanes": 16}),
    ("linear", {}),
    ("grid", {"res": 128, "iters": 20}),
    ("grid", {"res": 64, "iters": 10, "resumes": 4}),
]


def main(names):
    warnings.simplefilter("ignore")
    print(
        "| scene | method | PSNR dB | SSIM | shadow agreement | acne | undecided | uv texels p50 / p99 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in names or SCENES:
        sc = sdfbench.load(ROOT / "scenes" / f"{name}.toml")
        ref = load_golden(sc)
        for m, kw in CONFIGS:
            fr = sdfbench.render(sc, m, size=tuple(ref.meta["size"]), **kw)
            c = compare(fr, ref).to_dict()
            s, col, uv = c["shadow"], c["color"], c["uv"]
            print(
                f"| {name} | {m} {kw or ''} | {col['psnr']:.1f} | {col['ssim']:.3f} | {100 * s['agreement']:.2f}% | "
                f"{s['acne']:.4f} | {s['undecided']} | "
                + (f"{uv['texels']['p50']:.3g} / {uv['texels']['p99']:.3g}" if uv else "-")
                + " |",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
