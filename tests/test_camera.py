"""The camera's rays as the kernels get them (float64 on the host, clipped to the bounds); the depth converter inverts them."""

import numpy as np

from sdfbench.scene.camera import zbuffer_to_t


def test_ray_buffer_enters_the_bounds(scenes):
    """The kernels' rays (float64 on the host): the camera's directions; entries on the bounds'
    surface (or the eye, inside them) along the ray at t0; lengths to the exit; misses flagged."""
    from sdfbench.trace.rays import RAY_STRIDE, ray_buffer

    for name in ("sphere", "flat-faces", "csg"):
        sc = scenes[name]
        cam = sc.camera.with_size((64, 48))
        o, d = cam.rays()
        r = ray_buffer(sc, cam.size, 100.0, np.float64).reshape(*d.shape[:2], RAY_STRIDE)
        lo, hi = sc.bounds
        hit = r[..., 7] >= 0
        assert hit.any() and np.array_equal(r[..., 3:6], d)
        entry, t0 = r[..., :3], r[..., 6]
        assert np.allclose(entry[hit], o[hit] + t0[hit, None] * d[hit], atol=1e-12)
        on_face = np.isclose(entry, lo, atol=1e-9) | np.isclose(entry, hi, atol=1e-9)
        inside = np.all((entry >= lo - 1e-9) & (entry <= hi + 1e-9), -1)
        assert np.all(inside[hit] & (on_face.any(-1)[hit] | (t0[hit] == 0)))
        exit_ = entry + r[..., 7:8] * d
        assert np.all(
            np.isclose(exit_[hit], lo, atol=1e-9).any(-1)
            | np.isclose(exit_[hit], hi, atol=1e-9).any(-1)
        )
        # a miss: no point of the ray (sampled) is inside the bounds
        t = np.linspace(0, 50, 501)
        pts = o[~hit][:, None, :] + t[None, :, None] * d[~hit][:, None, :]
        assert not np.any(np.all((pts > lo) & (pts < hi), -1))
    r = ray_buffer(scenes["sphere"], (8, 6), 2.5, np.float64).reshape(6, 8, RAY_STRIDE)
    assert np.all(
        (r[..., 6] + r[..., 7] <= 2.5 + 1e-12) | (r[..., 7] < 0)
    )  # t_max clips the length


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
