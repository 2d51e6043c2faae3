"""The numerical constants shared across stages (kernels and numpy, code and tests), named and
explained in one place.  A constant that one module alone uses is named, with the reason for its
value, beside the function that uses it (for example the mesh reference's in
`sdfbench.truth.reference`, the blob cell lists' in `sdfbench.scene.blobs`)."""

# Blobs: floor of the local Lipschitz sum, to avoid 0/0 where no support is near (then the
# bound is the distance to the nearest support sphere anyway).
TINY_LIPSCHITZ = 1e-12

# Scene bounds derived from the tree are padded by this fraction of their largest extent, so a
# surface that touches its own bounding box is not clipped by the ray's entry test.
BOUNDS_PAD_FRACTION = 1e-3

# Normals: central-difference step h = NORMAL_H_ROOT x the scene's feature size (its smallest
# feature, or the bounds' thinnest side), at least NORMAL_H_ULPS float spacings of the hit's
# largest coordinate (kernels' normal_step).  Not a multiple of t or eps: an object seen from far
# away keeps its normals.  On a smooth surface the difference's truncation error grows as
# h^2 / size^2 and its rounding as u |x| / h, which balance near h = u^(1/3) size (u the unit
# roundoff: 2^-24, 2^-53); a crease (CSG) blurs the normals of a band h wide, so h is a quarter of
# that: at golden size, sphere tracing's normal p99 on csg is 5.0 degrees at u^(1/3), 0.06 at a
# quarter of it, while the sphere's stays 0.05 (so csg's normal_deg.p99 bound, which
# tests/test_accuracy.py checks, would fail at u^(1/3)).
NORMAL_H_ROOT = {"float": 2.0**-10, "double": 2.0**-20}
# The floor keeps the difference's rounding (a few ulps of |x| over 2 h) within about 1% of it where
# the feature is small against the coordinates: thin-plate (0.004 thick at |x| ~ 1) at 16 ulps had
# 0.11 degrees p99, at 256 0.026.
NORMAL_H_ULPS = 256

# Lipschitz checks: a measured slope may exceed L by float64 rounding only.
LIPSCHITZ_SAFETY_RTOL = 1e-6
# ... and a bound must be reached to at least this fraction near the surface (a safe bound that
# is far too loose makes steps needlessly short).
LIPSCHITZ_TIGHT_FRACTION = 0.5

# OpenCL float32 evaluator against numpy float64 at random points: |f_cl - f_np| <= this times
# (1 + |f|) times the scene's extent.  float32 has 2^-24 = 6e-8 relative precision; a few
# hundred operations on coordinates of size 1 to 10 give a few 1e-6.
EVAL_F32_RTOL = 2e-5

# Relaxed versus plain sphere tracing: hit masks may differ on silhouette pixels only, at most
# this fraction of the image (a grazing ray may converge on either side of eps).
RELAXED_MASK_FRACTION = 0.002

# A frame's normals on its hits must be unit within this (docs/design.md, Frame file): compare's
# angle is arccos of a clipped dot product, so a normal of length 2 turned 10 degrees would score 0.
NORMAL_UNIT_TOL = 1e-3
