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

# Normals: central-difference step h = max(eps_at_t, NORMAL_H_REL * t, NORMAL_H_MIN) (kernels'
# normal_step).  Tied to eps (the hit tolerance) and to t (float32 spacing grows with t); a step
# below the spacing of float32 at the hit makes the difference round to zero.
NORMAL_H_REL = {"float": 1e-4, "double": 1e-8}
NORMAL_H_MIN = {"float": 1e-5, "double": 1e-10}

# Camera: numpy float64 rays and the OpenCL float32 rays agree to this many float32 ulps of 1.
CAMERA_ULPS = 8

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
