"""Lane utilisation of the 16-lane packet sphere tracer: the steps the rays need over the steps
the packets run (each packet runs as long as its slowest lane), for packets of 16 x 1 pixels (a
row) and of 4 x 4 (a tile, what packet.cl traces).  Step counts are per ray, so this is a property
of the scene and the tracer, not of the device.

    python benchmarks/lane_utilisation.py
"""
import numpy as np

import sdfbench


def utilisation(steps: np.ndarray, tx: int, ty: int) -> float:
    """steps (H, W) int, W and H multiples of the packet: ray steps over packet steps x lanes."""
    H, W = steps.shape
    s = steps.reshape(H // ty, ty, W // tx, tx).swapaxes(1, 2).reshape(H // ty, W // tx, tx * ty)
    return s.sum() / (s.max(-1).sum() * tx * ty)


def main():
    for name, size in (("sphere", (1024, 1024)), ("flat-faces", (640, 480)), ("csg", (640, 480))):
        sc = sdfbench.load(f"scenes/{name}.toml")
        fr = sdfbench.render(sc, "sphere", size=size)
        print(f"{name} {size[0]}x{size[1]}: steps mean {fr.steps.mean():.2f}, p99 {np.percentile(fr.steps, 99):.0f}, "
              f"max {fr.steps.max()}; lane utilisation: rows of 16 {utilisation(fr.steps, 16, 1):.3f}, "
              f"4 x 4 tiles {utilisation(fr.steps, 4, 4):.3f}")


if __name__ == "__main__":
    main()
