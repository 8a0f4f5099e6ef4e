"""The numerical model: parameters (Table I, K, eps, units; ``parameters``), the friction
closures and bed fields (``rheology``, ``friction_fields``), the Warp functions and kernels
(``physics``: ``@wp.func`` only; ``kernels``), the solver (``solver``) and its memory
model (``memory``).

Imports nothing of ``slumpwarp`` outside ``slumpwarp.core``.
"""
