"""The stroke_aware weight grid (issue 15): the grid's sets in closed form, a tiny grid on the
linear plant, and the tool's strict JSON."""

from __future__ import annotations

import functools
import json

import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import LqrWeights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies import stroke_aware_grid as grid
from mmam_experiments.studies.pareto import TUNED_MMAM_WEIGHTS

W = TUNED_MMAM_WEIGHTS


def test_grid_sets_are_the_product_in_order_with_the_base_elsewhere():
    sets = grid.grid_sets(W, {"q2": (1.0, 2.0), "r2": (0.1, 0.2, 0.3)})
    assert len(sets) == 6
    assert [(s.q2, s.r2) for s in sets] == [(1.0, 0.1), (1.0, 0.2), (1.0, 0.3), (2.0, 0.1), (2.0, 0.2), (2.0, 0.3)]
    assert all((s.q1, s.q3, s.q4, s.r1) == (W.q1, W.q3, W.q4, W.r1) for s in sets)
    # The stated grids: 2^4 sets, then 3^5.
    assert len(grid.grid_sets(W, grid.GRID_1)) == 16
    with pytest.raises(ExperimentError, match="a grid axis must be one of q2, q3, q4, r1, r2 with values, got 'q1'"):
        grid.grid_sets(W, {"q1": (1.0,)})
    with pytest.raises(ExperimentError, match="got 'r1': \\(\\)"):
        grid.grid_sets(W, {"r1": ()})


def test_a_design_that_does_not_exist_is_an_infeasible_row():
    row = grid.evaluate_set((7, LqrWeights(q1=0.0, q2=0.0, q3=0.0, q4=0.0, r1=1.0, r2=1.0), 0.05, 1.0, "linear"))
    assert row["index"] == 7 and not row["feasible"] and row["reason"].startswith("design: ")


def test_a_tiny_grid_on_the_linear_plant():
    """Two sets, then two around the better one (1 s window). Where the MPC never had to solve,
    stroke_aware is the LQR bit for bit (test_mpc), so that row's rms is the mmam LQR's on the
    same strike and window: the grid's runs are the stated ones (on the fast loop, to 1e-12)."""
    from mmam_experiments.simulation import simulate_impulse

    result = grid.run_grid(window_s=1.0, jobs=1, progress=False, grid_1={"r2": (W.r2, 3e-3)},
                           factors={"r2": (1.0, 0.1)}, q4_values=())
    rows_1, rows_2 = result["grid_1"], result["grid_2"]
    assert [r["index"] for r in rows_1 + rows_2] == [0, 1, 2, 3] and result["n_sets"] == 4
    assert result["best_1"] == min((r for r in rows_1 if r["feasible"]), key=lambda r: r["rms_y_m"])
    centre = result["best_1"]["weights"]
    assert [r["weights"]["r2"] for r in rows_2] == pytest.approx([centre["r2"], 0.1 * centre["r2"]], rel=1e-12)
    assert all(r["weights"]["q2"] == centre["q2"] for r in rows_2)
    assert result["best"] == min((r for r in rows_1 + rows_2 if r["feasible"]), key=lambda r: r["rms_y_m"])
    rig = load_rig_parameters()
    unconstrained = [r for r in rows_1 + rows_2 if r.get("solves") == 0]
    assert unconstrained, "no row without a QP solve: pick a grid where the LQR keeps the stroke"
    for r in unconstrained:
        lqr = simulate_impulse(rig, "mmam", LqrWeights(**r["weights"]), strike_time_s=0.5, duration_s=1.5,
                               plant="linear")
        # The grid runs on the fast loop: the reference's numbers to its stated 1e-12 (test_fast_loop).
        assert r["rms_y_m"] == pytest.approx(lqr.metrics["rms_y_m"], rel=1e-12)
        assert r["peak_stroke_m"] == pytest.approx(lqr.metrics["peak_stroke_m"], rel=1e-12)
    for r in rows_1 + rows_2:
        assert r["feasible"] == (r["peak_stroke_m"] <= rig.stroke_limit and r["fallbacks"] == 0)


def test_rank_of_the_committed_weights():
    rows = [{"weights": W.as_dict(), "feasible": True, "rms_y_m": 2.0},
            {"weights": LqrWeights(q1=1.0, q2=1.0, q3=1.0, q4=1.0, r1=1.0, r2=1.0).as_dict(), "feasible": True,
             "rms_y_m": 1.0},
            {"weights": LqrWeights(q1=1.0, q2=2.0, q3=1.0, q4=1.0, r1=1.0, r2=1.0).as_dict(), "feasible": False,
             "rms_y_m": 0.5}]
    assert grid._rank_of(rows, W) == 2
    assert grid._rank_of(rows, LqrWeights(q1=1.0, q2=2.0, q3=1.0, q4=1.0, r1=1.0, r2=1.0)) is None  # infeasible


def test_the_tool_prints_strict_json(monkeypatch, capsys):
    tiny = functools.partial(grid.run_grid, grid_1={"r2": (W.r2,)}, factors={}, q4_values=(0.5,))
    monkeypatch.setattr(grid, "run_grid", tiny)
    assert grid.main(["--window", "1", "--jobs", "1", "--quiet", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert doc["n_sets"] == 2 and doc["window_s"] == 1.0 and doc["plant"] == "linear"
    assert doc["committed"]["rank"] is None and doc["committed"]["is_best"] is False  # not in this grid
