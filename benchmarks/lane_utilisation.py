"""Lane utilisation of the 16-lane packet sphere tracer: the steps the rays need over the steps
the packets run (each packet runs as long as its slowest lane), for packets of 16 x 1 pixels (a
row) and of 4 x 4 (a tile, what packet.cl traces), and for the work-item's pair of tiles one
above the other (packet.cl steps both until both are done).  Step counts are per ray, so this is
a property of the scene and the tracer, not of the device.  Also the bound on refilling at the
packet's grain: a work-item with a column of q tiles and two packet slots, each slot taking the
next tile when its packet ends, against the pairs' loop iterations.

    python benchmarks/lane_utilisation.py
"""

import numpy as np

import sdfbench
from sdfbench import paths


def utilisation(steps: np.ndarray, tx: int, ty: int) -> float:
    """steps (H, W) int, W and H multiples of the packet: ray steps over packet steps x lanes."""
    H, W = steps.shape
    s = steps.reshape(H // ty, ty, W // tx, tx).swapaxes(1, 2).reshape(H // ty, W // tx, tx * ty)
    return s.sum() / (s.max(-1).sum() * tx * ty)


def _tile_steps(steps: np.ndarray) -> np.ndarray:
    """(H // 4, W // 4): each 4 x 4 tile's largest step count (the steps its packet runs)."""
    H, W = steps.shape
    return steps.reshape(H // 4, 4, W // 4, 4).max(axis=(1, 3))


def refill_gain(steps: np.ndarray, q: int) -> float:
    """The pairs' loop iterations (sum over pairs of the larger tile's steps) over those of two
    slots filled greedily from a column of q tiles a work-item (the larger slot's sum)."""
    m = _tile_steps(steps)
    pairs = np.maximum(m[0::2], m[1::2]).sum()
    slots = 0
    for col in m.T:
        for r0 in range(0, len(col), q):
            load = [0, 0]
            for v in col[r0 : r0 + q]:
                load[int(load[1] < load[0])] += v
            slots += max(load)
    return pairs / slots


def main():
    for name, size in (("sphere", (1024, 1024)), ("flat-faces", (640, 480)), ("csg", (640, 480))):
        sc = sdfbench.load(paths.bundled_scene(name))
        fr = sdfbench.render(sc, "sphere", size=size)
        print(
            f"{name} {size[0]}x{size[1]}: steps mean {fr.steps.mean():.2f}, p99 {np.percentile(fr.steps, 99):.0f}, "
            f"max {fr.steps.max()}; lane utilisation: rows of 16 {utilisation(fr.steps, 16, 1):.3f}, "
            f"4 x 4 tiles {utilisation(fr.steps, 4, 4):.3f}, pairs of tiles {utilisation(fr.steps, 4, 8):.3f}; "
            f"two slots refilled from columns of 4 / 16 / 64 tiles: "
            f"{' / '.join(f'{refill_gain(fr.steps, q):.3f}x' for q in (4, 16, 64))} fewer loop iterations"
        )


if __name__ == "__main__":
    main()
