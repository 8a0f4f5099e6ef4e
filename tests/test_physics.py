"""Each @wp.func alone against a NumPy oracle."""

import numpy as np
import warp as wp

from slumpwarp.core import physics


def hll_oracle(hl, ul, hr, ur, h_dry):
    """Textbook HLL for the shallow-layer system, written independently in NumPy."""
    out = np.zeros((hl.size, 2))
    for k in range(hl.size):
        a, b, c, d = hl[k], ul[k], hr[k], ur[k]
        if a <= h_dry and c <= h_dry:
            continue
        ca, cc = np.sqrt(a), np.sqrt(c)
        if a <= h_dry:
            sl, sr = d - 2 * cc, d + cc
        elif c <= h_dry:
            sl, sr = b - ca, b + 2 * ca
        else:
            sl, sr = min(b - ca, d - cc), max(b + ca, d + cc)
        fl = np.array([a * b, a * b * b + a * a / 2])
        fr = np.array([c * d, c * d * d + c * c / 2])
        ul_, ur_ = np.array([a, a * b]), np.array([c, c * d])
        if sl >= 0:
            out[k] = fl
        elif sr <= 0:
            out[k] = fr
        else:
            out[k] = (sr * fl - sl * fr + sl * sr * (ur_ - ul_)) / (sr - sl)
    return out


@wp.kernel
def _hll_kernel(hl: wp.array(dtype=wp.float64), ul: wp.array(dtype=wp.float64),
                hr: wp.array(dtype=wp.float64), ur: wp.array(dtype=wp.float64),
                out: wp.array2d(dtype=wp.float64)):
    k = wp.tid()
    fm, fq = physics.hll_flux(hl[k], ul[k], hr[k], ur[k], wp.float64(1e-10))
    out[k, 0] = fm
    out[k, 1] = fq


@wp.kernel
def _friction_kernel(q: wp.array(dtype=wp.float64), impulse: wp.array(dtype=wp.float64),
                     out: wp.array(dtype=wp.float64)):
    k = wp.tid()
    out[k] = physics.coulomb_friction(q[k], impulse[k])


@wp.kernel
def _minmod_kernel(a: wp.array(dtype=wp.float32), b: wp.array(dtype=wp.float32),
                   out: wp.array(dtype=wp.float32)):
    k = wp.tid()
    out[k] = physics.limited_slope(a[k], b[k], wp.float32(1.0))  # theta = 1: minmod


def test_hll_flux_matches_oracle():
    rng = np.random.default_rng(0)
    n = 400
    hl, hr = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    hl[::7] = 0.0  # dry left states
    hr[::5] = 0.0  # dry right states
    ul, ur = rng.normal(0, 2, n), rng.normal(0, 2, n)
    ul[hl == 0] = 0.0
    ur[hr == 0] = 0.0
    out = wp.zeros((n, 2), dtype=wp.float64, device="cpu")
    wp.launch(_hll_kernel, dim=n, inputs=[wp.array(a, dtype=wp.float64, device="cpu")
                                          for a in (hl, ul, hr, ur)] + [out], device="cpu")
    np.testing.assert_allclose(out.numpy(), hll_oracle(hl, ul, hr, ur, 1e-10), rtol=1e-13, atol=1e-15)


def test_hll_flux_is_consistent():
    """F(U, U) equals the physical flux: the property every consistent flux must have."""
    rng = np.random.default_rng(1)
    h, u = rng.uniform(0.01, 1, 50), rng.normal(0, 1, 50)
    out = wp.zeros((50, 2), dtype=wp.float64, device="cpu")
    arrays = [wp.array(a, dtype=wp.float64, device="cpu") for a in (h, u, h, u)]
    wp.launch(_hll_kernel, dim=50, inputs=arrays + [out], device="cpu")
    np.testing.assert_allclose(out.numpy(), np.stack([h * u, h * u * u + h * h / 2], 1), rtol=1e-13)


def test_coulomb_friction_stops_but_never_reverses():
    rng = np.random.default_rng(2)
    q = rng.normal(0, 1, 1000)
    impulse = rng.uniform(0, 1.5, 1000)
    out = wp.zeros(1000, dtype=wp.float64, device="cpu")
    wp.launch(_friction_kernel, dim=1000, inputs=[wp.array(q, dtype=wp.float64, device="cpu"),
                                                  wp.array(impulse, dtype=wp.float64, device="cpu"), out],
              device="cpu")
    r = out.numpy()
    expected = np.where(np.abs(q) <= impulse, 0.0, q - np.sign(q) * impulse)
    np.testing.assert_array_equal(r, expected)
    assert np.all(r * q >= 0), "friction reversed the motion"
    assert np.all(r[np.abs(q) <= impulse] == 0.0), "below the threshold the result must be exactly zero"


def test_minmod_float32():
    a = np.array([1, -1, 2, -3, 0, 1], dtype=np.float32)
    b = np.array([2, -0.5, -1, -1, 5, 0], dtype=np.float32)
    out = wp.zeros(6, dtype=wp.float32, device="cpu")
    wp.launch(_minmod_kernel, dim=6, inputs=[wp.array(a, device="cpu"), wp.array(b, device="cpu"), out],
              device="cpu")
    np.testing.assert_array_equal(out.numpy(), np.array([1, -0.5, 0, -1, 0, 0], dtype=np.float32))
