"""The paper's constants and ours, in one place, each with where its number comes from.

Two kinds of number, under different names:

* ``PAPER_*``: the values the paper prints (Hogg, "Two-dimensional granular slumps down
  slopes", eq. 2.20 and the rescaled problem's arrest, sec. 2.4), to the figures printed:
  t_s = 1.278/eps^2, Hh(0, T_s) = 1.476, h_inf = 1.155 eps^2. The figures (Fig. 4's solid
  line, Fig. 5's mass-conservation trend 2 eps / 1.155) draw the paper's line with these.
* the unprefixed names: what this package computes for the same rescaled problem (2.18-2.19)
  with `slumpwarp.theory.rescaled`: Richardson extrapolation over the grid (dy = 0.02 ..
  0.0025) and over the start time T0 -> 0, value and error bar, as tabulated in
  docs/theory.md sec. 1 (written by scripts/rescaled_problem.py). The theory curves and their
  departures (`theory_curves`, ``slumpwarp theory``) are measured against these.

They differ by about 1 % in T_s and Hh(0, T_s) and agree in h_inf's coefficient to the
paper's three printed figures (docs/theory.md explains why).
"""

#: T_s = eps^2 t_s, the back wall's arrest time in the rescaled problem (ours, docs/theory.md sec. 1)
T_S = 1.26521
T_S_ERROR = 9.4e-6
#: Hh(0, T_s), the rescaled wall depth at the arrest (ours, docs/theory.md sec. 1)
H_HAT_WALL = 1.46070
H_HAT_WALL_ERROR = 2.5e-5
#: h_inf = H_INF_COEFFICIENT eps^2 (eq. 2.20) = H_HAT_WALL / T_S (ours, docs/theory.md sec. 1)
H_INF_COEFFICIENT = 1.15452
H_INF_COEFFICIENT_ERROR = 1.4e-5

#: the paper's printed t_s eps^2 (eq. 2.20)
PAPER_T_S = 1.278
#: the paper's printed Hh(0, T_s) (the rescaled problem's wall depth at the arrest)
PAPER_H_HAT_WALL = 1.476
#: the paper's printed coefficient of h_inf = 1.155 eps^2 (eq. 2.20; = 1.476 / 1.278)
PAPER_H_INF_COEFFICIENT = 1.155
