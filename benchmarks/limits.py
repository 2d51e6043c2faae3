"""The measurements behind two input limits: the program build time grows with the node count
(sdfbench/scene/model.py MAX_NODES), and blob cell lists keep time and memory in check for large
blob counts.

    python benchmarks/limits.py nodes 64 128 256 512     # program build time against node count
    python benchmarks/limits.py blobs 10000 100000       # time and peak memory against blob count

nodes: a union of n random spheres, its scalar and 16-lane sphere-tracer programs built (set
POCL_CACHE_DIR to an empty folder: a cached build measures nothing).  blobs: random blobs of radius
0.1 in [-1, 1]^3, prepared and rendered at 16x16; peak RSS of this process (run one count per
process for a clean figure).
"""

import resource
import sys

import numpy as np

from sdfbench.bench.timing import timed, wall_ms
from sdfbench.scene.model import from_dict
from sdfbench.trace import prepare

CAMERA = {"eye": [0, 0, -4], "target": [0, 0, 0], "size": [16, 16]}


def nodes(n: int) -> str:
    rng = np.random.default_rng(0)
    kids = [
        {"type": "sphere", "radius": 0.05, "center": rng.uniform(-1, 1, 3).tolist()}
        for _ in range(n)
    ]
    sc = from_dict({"camera": CAMERA, "shape": {"type": "union", "children": kids}})
    scalar, packet = wall_ms(prepare, sc, "sphere"), wall_ms(prepare, sc, "sphere", lanes=16)
    return f"{n + 1} nodes: scalar build {scalar / 1e3:.1f} s, 16-lane build {packet / 1e3:.1f} s"


def blobs(n: int) -> str:
    sc = from_dict(
        {
            "camera": CAMERA,
            "shape": {
                "type": "blobs",
                "random": {"count": n, "seed": 1, "extent": 1.0, "radius": 0.1},
            },
        }
    )
    ms, fr = timed(lambda: prepare(sc, "sphere").run())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return (
        f"{n} blobs: prepare + render {ms / 1e3:.1f} s, peak RSS {peak:.2f} GB, "
        f"{int(fr.hit.sum())} hits"
    )


if __name__ == "__main__":
    what, counts = sys.argv[1], [int(a) for a in sys.argv[2:]]
    for n in counts:
        print({"nodes": nodes, "blobs": blobs}[what](n), flush=True)
