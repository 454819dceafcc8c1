"""Basins of attraction of the 1-DOF backlash oscillator at W = 0.52, where a period-1
double-sided orbit and the period-2 orbit born at the lower branch's period doubling coexist
with an unstable period-1 orbit (harmonic balance from the static start)."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.poincare import RecordSettings
from geardyn.errors import ConfigError
from geardyn.studies.attractors import (
    BasinPlan,
    basins,
    basins_dataset,
    default_ranges,
    identify_attractors,
    run_basins,
)
from geardyn.sweeps.executor import ProcessExecutor

SETTINGS = RecordSettings(transient=200, record=40)


def oscillator(zeta: float = 0.05, f0: float = 0.2, f1: float = 0.2) -> g.System:
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


@pytest.fixture(scope="module")
def result():
    s = oscillator()
    # a grid that contains cells of the period-2 basin (found on a 21 x 21 grid)
    return basins(s, 0.52, grid=(9, 5), x_range=(1.2, 2.8), v_range=(-0.2, 0.2),
                  settings=SETTINGS)


def test_attractors_are_found_and_matched(result):
    labels = sorted(a.label for a in result.attractors)
    assert labels == ["period-1", "period-2"]
    assert result.ids.shape == (5, 9) and set(np.unique(result.ids)) == {1, 2}
    assert sum(a.cells for a in result.attractors) == result.ids.size
    # cells of one attractor share its Poincare points; the two attractors differ
    for c in result.cells:
        a = result.attractors[result.ids[c.row, c.col] - 1]
        assert c.motion.period == a.period
        pts = np.column_stack([c.q[-a.period:], c.dq[-a.period:]])
        ref = np.column_stack([a.q, a.dq])
        assert np.min(np.abs(pts[:, None, :] - ref[None, :, :]).max(axis=2), axis=1).max() < 1e-4
    p1 = next(a for a in result.attractors if a.period == 1)
    p2 = next(a for a in result.attractors if a.period == 2)
    assert abs(p1.q[0] - p2.q[0]) > 0.1 and p1.impact == "double_sided"
    assert p2.impact == "single_sided"


def test_hb_markers_cover_the_attractors_and_the_unstable_orbit(result):
    hb = result.hb
    stable = [m for m in hb if m.stable]
    unstable = [m for m in hb if not m.stable]
    assert {m.period for m in stable} == {1, 2}
    assert len(unstable) == 1 and unstable[0].period == 1 and unstable[0].max_multiplier > 1
    for a in result.attractors:  # the stable HB solutions sit on the integrated attractors
        m = next(m for m in stable if m.period == a.period)
        d = np.abs(np.sort(m.x) - np.sort(a.x)).max()
        assert d < 1e-3 * max(1.0, float(np.ptp(result.plan.x_values)))


def test_ids_do_not_depend_on_the_executor(result):
    pool = ProcessExecutor(2)
    try:
        again = run_basins(result.plan, executor=pool, hb=False)
    finally:
        pool.close()
    assert np.array_equal(again.ids, result.ids)
    for a, b in zip(sorted(again.cells, key=lambda c: (c.row, c.col)),
                    sorted(result.cells, key=lambda c: (c.row, c.col)), strict=True):
        assert np.array_equal(a.q, b.q) and a.motion == b.motion


def test_grid_plan_outputs_and_validation(result, tmp_path):
    plan = result.plan
    x0, v0 = plan.initial(2, 3)
    assert x0[0] == plan.x_values[3] and v0[0] == plan.v_values[2]
    cols = result.columns()
    assert list(cols)[:5] == ["x0", "v0", "attractor", "motion", "period"]
    assert len(cols["x0"]) == 45 and set(cols["attractor"]) == {1, 2}
    ds = result.to_dataset()
    assert ds["attractor"].shape == (5, 9)
    assert np.array_equal(ds["attractor"].values, result.ids)
    assert basins_dataset(result).sizes == {"v0": 5, "x0": 9}
    written = result.write(tmp_path / "b")
    assert {p.name for p in written} >= {"basins.csv", "attractors.json", "basins.nc",
                                         "basins.png"}
    (xr, vr) = default_ranges(oscillator(), 0.52)
    assert xr == pytest.approx((1.2 - 3.0, 1.2 + 3.0)) and vr == pytest.approx((-3.0, 3.0))
    with pytest.raises(ConfigError):
        BasinPlan(oscillator(), 0.52, (0.0,), (0.0,), dof=1)
    # identification is by row-major first appearance whatever the cell order
    ids, atts = identify_attractors(list(reversed(result.cells)), plan.shape, 1e-2, 0.1)
    assert np.array_equal(ids, result.ids)
