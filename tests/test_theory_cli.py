"""Theory curves (issue 3): asymptotic constants, the batched h_inf(eps) curve and its
departures, the axisymmetric sweep and fit, their CLI, and validity errors of analytic.py."""

import json

import numpy as np
import pytest

from slumpwarp.theory import analytic as an
from slumpwarp.theory import theory_curves as tc
from slumpwarp.cli import main
from slumpwarp.core.parameters import Numerics, ParameterError


@pytest.mark.slow
def test_asymptotic_json(tmp_path, capsys):
    png = tmp_path / "fig2.png"
    assert main(["asymptotic", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"T_s", "H_hat_wall", "h_inf_coefficient", "t_s_coefficient", "error_estimate"}
    assert out["h_inf_coefficient"] == pytest.approx(out["H_hat_wall"] / out["T_s"])
    assert out["t_s_coefficient"] == out["T_s"]
    for key, ref in (("T_s", tc.T_S), ("h_inf_coefficient", tc.H_INF_COEFFICIENT)):
        assert abs(out[key] - ref) <= out["error_estimate"][key]
        assert out["error_estimate"][key] < 1e-3
    assert png.stat().st_size > 0


@pytest.mark.slow
def test_curve_json_has_solve_records_and_plot(tmp_path, capsys):
    png = tmp_path / "curve.png"
    assert main(["curve", "--eps-min", "0.4", "--eps-max", "1.2", "--count", "3", "--cells-per-lock", "8",
                 "--device", "cpu", "--json", "--no-deposit", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["members"]) == 3
    assert main(["solve", "--eps", "0.4", "--cells-per-lock", "8", "--device", "cpu", "--json", "--no-deposit"]) == 0
    solo = json.loads(capsys.readouterr().out)["members"][0]
    assert set(out["members"][0]) == set(solo)
    assert out["members"][0]["h_inf"] == pytest.approx(solo["h_inf"], rel=1e-12)
    assert png.stat().st_size > 0


def test_curve_table(capsys):
    assert main(["curve", "--eps-min", "0.5", "--eps-max", "1.2", "--count", "3", "--cells-per-lock", "8",
                 "--device", "cpu"]) == 0
    out = capsys.readouterr().out
    assert "departs from its asymptote by 10%" in out


@pytest.mark.parametrize("argv", [["curve", "--eps-min", "0"], ["curve", "--eps-min", "0.5", "--eps-max", "0.3"],
                                  ["curve", "--count", "0"], ["asymptotic", "--cell-width", "-1"],
                                  ["asymptotic", "--plot", "x.txt"]])
def test_theory_cli_bad_input(argv, capsys):
    assert main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_h_inf_curve_wall_only_matches_full_runs():
    eps = [0.3, 0.6]
    full, _ = tc.h_inf_curve(eps, Numerics(cells_per_lock=10), device="cpu")
    wall, _ = tc.h_inf_curve(eps, Numerics(cells_per_lock=10), device="cpu", wall_only=True)
    assert np.allclose(wall.h_inf, full.h_inf, rtol=1e-12)
    assert np.allclose(full.h_inf_ratio, 1.0, atol=0.06)


def test_h_inf_is_one_where_the_wall_never_moves():
    curve, _ = tc.h_inf_curve([1.2], Numerics(cells_per_lock=10), device="cpu")
    assert curve.h_inf[0] == 1.0 and np.isnan(curve.t_wall_arrest[0])


def test_departures():
    eps = np.array([0.1, 0.2, 0.3, 0.4])
    ratio = np.array([1.0, 1.02, 1.04, 1.2])
    d1, d5, d10 = tc.departures(eps, ratio)
    assert d1.eps == pytest.approx(0.15) and d1.bracket == (0.1, 0.2)
    assert d5.eps == pytest.approx(0.30625)
    assert d10.eps == pytest.approx(0.3375)
    (never,) = tc.departures(eps, np.ones(4), thresholds=(0.01,))
    assert never.eps is None
    (first,) = tc.departures(eps, ratio + 0.5, thresholds=(0.01,))
    assert first.below_grid and first.eps == 0.1


def test_axisymmetric_sweep_scales_like_one_over_A():
    A = np.array([10.0, 20.0, 40.0])
    sweep = tc.axisymmetric_sweep(A, cells_per_lock=8, device="cpu")
    fit = tc.fit_power_law(A, sweep.h_inf, A_min=10)
    assert fit.exponent == pytest.approx(-1.0, abs=0.03)
    assert np.all(np.isfinite(sweep.h_inf))
    full = tc.axisymmetric_sweep(A[:1], cells_per_lock=8, device="cpu", wall_only=False)
    assert full.h_inf[0] == pytest.approx(sweep.h_inf[0], rel=1e-12)


def test_fit_power_law_recovers_an_exponent_and_refuses_too_few_points():
    A = np.geomspace(1, 1000, 7)
    fit = tc.fit_power_law(A, 1.1 * A**-0.9, A_min=1)
    assert fit.exponent == pytest.approx(-0.9) and fit.prefactor == pytest.approx(1.1)
    with pytest.raises(ParameterError, match="at least 3"):
        tc.fit_power_law(A, A**-1.0, A_min=500)


@pytest.mark.slow
def test_solve_axisymmetric_cli(tmp_path, capsys):
    png = tmp_path / "ax.png"
    assert main(["solve", "--geometry", "axisymmetric", "--aspect-parameter", "10", "--cells-per-lock", "8",
                 "--device", "cpu", "--json", "--no-deposit", "--plot", str(png)]) == 0
    rec = json.loads(capsys.readouterr().out)["members"][0]
    assert rec["geometry"] == "axisymmetric" and rec["aspect_parameter"] == 10.0 and rec["eps"] is None
    assert rec["h_inf"] * 10 == pytest.approx(1.1, abs=0.05)
    assert png.stat().st_size > 0


def test_analytic_refuses_points_outside_validity():
    with pytest.raises(ParameterError, match="t = 1"):
        an.interaction_region(0.2, 0.5)
    with pytest.raises(ParameterError, match=r"1 \+ 2t - 3 t\^\(1/3\)"):
        an.interaction_region(5.0, 2.0)
    with pytest.raises(ParameterError, match="t = 0"):
        an.drag_free_lock(0.5, 0.0)
    with pytest.raises(ParameterError, match="x = -0.1"):
        an.drag_free_lock(-0.1, 2.0)
    assert np.isfinite(an.drag_free_lock([0.1, 3.0, 10.0], 2.0).h).all()
