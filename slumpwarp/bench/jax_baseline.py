"""The GPU baseline a user would write instead: the NumPy baseline's lines under ``jax.jit``.

Same scheme, same functions (``numpy_baseline`` with ``xp = jax.numpy``): whole
(member, cell) arrays, ``lax.fori_loop`` over the steps, one compiled program.
Used only by the benchmark; JAX is optional (the GPU machines have it, the
package does not depend on it). float64 needs JAX's x64 mode, which this module
switches on when it is imported (float32 arrays stay float32).
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..core.parameters import DEFAULT_LIMITER_THETA
from . import numpy_baseline


def available() -> bool:
    try:
        import jax  # noqa: F401
    except ImportError:
        return False
    return True


def _jax():
    # JAX would otherwise take 75% of the GPU's memory at start, beside Warp's arrays
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    import jax
    jax.config.update("jax_enable_x64", True)
    return jax


def advance_program(dx: float, cfl: float, h_dry: float, n_steps: int,
                    theta: float = DEFAULT_LIMITER_THETA):
    """A jitted ``(h, q, G, F) -> (h, q, t)`` making n_steps Heun steps of every member."""
    jax = _jax()
    jnp = jax.numpy

    def body(_, carry):
        h, q, motion, t, G, F = carry
        h, q, motion, dt = numpy_baseline.heun_step(h, q, motion, t, G, F, dx, cfl,
                                                    h.dtype.type(h_dry), theta, jnp)
        return h, q, motion, t + dt, G, F

    @jax.jit
    def run(h, q, G, F):
        t = jnp.zeros(h.shape[0], dtype=jnp.float64)
        motion = numpy_baseline.initial_motion(h, q, jnp)
        h, q, _, t, _, _ = jax.lax.fori_loop(0, n_steps, body, (h, q, motion, t, G, F))
        return h, q, t

    return run


def time_advance(h0: np.ndarray, gravity_term, friction_term, dx, cfl, h_dry, n_steps,
                 repeats: int = 3, theta: float = DEFAULT_LIMITER_THETA) -> tuple[float, np.ndarray, np.ndarray]:
    """Best wall time of n_steps steps (after a compiling warm-up) and the final (h, q)."""
    jax = _jax()
    jnp = jax.numpy
    dtype = h0.dtype
    h = jnp.asarray(h0)
    q = jnp.zeros_like(h)
    G = jnp.asarray(np.asarray(gravity_term, dtype=dtype)[:, None])
    F = jnp.asarray(np.asarray(friction_term, dtype=dtype)[:, None])
    run = advance_program(dx, cfl, h_dry, n_steps, theta)
    out = run(h, q, G, F)
    jax.block_until_ready(out)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = run(h, q, G, F)
        jax.block_until_ready(out)
        walls.append(time.perf_counter() - t0)
    return min(walls), np.asarray(out[0]), np.asarray(out[1])
