"""The camera formula in numpy and in OpenCL agree to a few ulps; the depth converter inverts it."""

import numpy as np

from sdfbench import tolerances
from sdfbench.trace import probes
from sdfbench.scene.camera import zbuffer_to_t


def test_numpy_and_opencl_rays_agree(scenes):
    for name in ("sphere", "flat-faces", "csg"):
        sc = scenes[name]
        _, d_np = sc.camera.rays()
        d_cl = probes.camera_dirs_cl(sc)
        ulp = np.spacing(np.float32(1))
        assert np.abs(d_cl - d_np).max() <= tolerances.CAMERA_ULPS * ulp, name
        d64 = probes.camera_dirs_cl(sc, precision="double")
        assert np.abs(d64 - d_np).max() <= 1e-14


def test_pixel_convention(scenes):
    cam = scenes["sphere"].camera.with_size((4, 2))
    _, d = cam.rays()
    fwd, right, up = cam.basis()
    assert (d[0, 0] @ up) > 0 and (d[1, 0] @ up) < 0  # row 0 is the top
    assert (d[0, 0] @ right) < 0 and (d[0, 3] @ right) > 0  # column 0 is the left
    assert np.allclose(np.linalg.norm(d, axis=-1), 1)


def test_zbuffer_to_t_roundtrip(scenes):
    cam = scenes["sphere"].camera.with_size((16, 12))
    _, d = cam.rays()
    fwd, _, _ = cam.basis()
    t = np.full((12, 16), 2.5)
    z = t * (d @ fwd)
    assert np.allclose(zbuffer_to_t(z, cam), t, rtol=1e-6)
    near, far = 0.1, 50.0
    ndc = (far + near - 2 * near * far / z) / (far - near)
    assert np.allclose(zbuffer_to_t(ndc, cam, ndc=True, near=near, far=far), t, rtol=1e-5)
