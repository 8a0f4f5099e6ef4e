"""The numerical model: parameters (Table I, K, eps, units; ``parameters``), the friction
closures and bed fields (``rheology``, ``friction_fields``), the Warp functions and kernels
(``physics``: ``@wp.func`` only; the ``kernels`` package), the solver (``solver``, with its
parts ``status``, ``device``, ``state`` and ``results``) and its memory model (``memory``).

Imports nothing of ``slumpwarp`` outside ``slumpwarp.core``.
"""
