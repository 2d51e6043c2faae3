"""Floats of failures found, frozen so they replay exactly.  Each entry: what failed, the scene
(as data), the camera (a 1x1 image: its only ray is normalize(target - eye)), and the method."""

FROZEN = [
    {
        "what": "relaxed tracer accepted a point past the surface: from the bounds entry (d = 0.002) "
        "the step 1.6 d landed 0.0012 inside, and the overlap test on |d| still passed; "
        "found by test_sphere_depth_closed_form[relaxed] at pixel (160, 119) of scenes/sphere.toml",
        "shape": {"type": "sphere", "radius": 1.0},
        "eye": [0.0, 0.0, -3.0],
        "target": [-0.0017258847023434807, 0.00172588470234345, -2.000002978682442],
        "method": "relaxed",
        "params": {"omega": 1.6, "eps": 1e-4},
        "overshoot_before_fix": 0.0012071222453511332,
    },
]
