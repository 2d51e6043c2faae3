"""Lane utilisation of the 16-lane packet sphere tracer: the steps the rays need over the steps
the packets run (each packet runs as long as its slowest lane).  Step counts are per ray, so this
is a property of the scene and the tracer, not of the device.

    python benchmarks/lane_utilisation.py
"""
import numpy as np

import sdfbench

LANES = 16


def main():
    for name, size in (("sphere", (1024, 1024)), ("flat-faces", (640, 480)), ("csg", (640, 480))):
        sc = sdfbench.load(f"scenes/{name}.toml")
        fr = sdfbench.render(sc, "sphere", size=size, lanes=LANES)
        W, H = size
        s = fr.steps.reshape(H, W // LANES, LANES)
        use = s.sum() / (s.max(-1).sum() * LANES)
        print(f"{name} {W}x{H}: steps mean {fr.steps.mean():.2f}, p99 {np.percentile(fr.steps, 99):.0f}, "
              f"max {fr.steps.max()}; lane utilisation {use:.3f}")


if __name__ == "__main__":
    main()
