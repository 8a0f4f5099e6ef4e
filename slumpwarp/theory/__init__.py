"""Theory: the exact and asymptotic solutions (``analytic``), the rescaled problem
(``rescaled``), the theory curves computed from the solver (``theory_curves``), the linear
stability of a steady uniform flow (``linear_stability``), the inviscid deposition wave of
the hysteresis law (``deposition_wave``) and its retrogressive failure wave into a static
layer, with and without viscosity (``retrogressive_wave``).

May import ``slumpwarp.core``; never ``ensemble``, ``analysis`` or ``cli``.
"""
