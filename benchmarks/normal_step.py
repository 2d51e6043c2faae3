import sys
import warnings

import sdfbench
from sdfbench import tolerances, trace
from sdfbench.compare.metrics import compare
from sdfbench.truth import golden

warnings.simplefilter("ignore")
for e in [float(v) for v in sys.argv[1:]]:
    tolerances.NORMAL_H_ROOT["float"] = 2.0**-e
    row = []
    for name in (
        "sphere",
        "csg",
        "morph",
        "blobs",
        "flat-faces",
        "torus",
        "thin-plate",
        "ellipsoid",
        "smooth-displace",
    ):
        sc = sdfbench.load(f"scenes/{name}.toml")
        ref = golden.load_golden(sc)
        out = []
        for m in ("sphere", "linear"):
            fr = trace.render(sc, m, size=golden.golden_size(sc))
            out.append(compare(fr, ref).get("normal_deg.p99"))
        row.append(f"{name} {out[0]:.3f}/{out[1]:.3f}")
    print(f"2^-{e:g}:", "  ".join(row), flush=True)
