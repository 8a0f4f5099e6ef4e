"""Theory: the exact and asymptotic solutions (``analytic``), the rescaled problem
(``rescaled``) and the theory curves computed from the solver (``theory_curves``).

May import ``slumpwarp.core``; never ``ensemble``, ``analysis`` or ``cli``.
"""
