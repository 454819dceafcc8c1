"""The structured (Woodbury) solves of the HB Jacobian against the dense ones: matrix-free
products, direct and GMRES-preconditioned bordered solves, and continuation with the
reference-point preconditioner (same branch as with direct solves; a resumed run takes the
very same steps)."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.driver import Continuation
from geardyn.continuation.frc import frequency_response
from geardyn.continuation.journal import state_record
from geardyn.harmonic import linsolve
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.linsolve import gmres
from geardyn.harmonic.residual import HBProblem

N = 60  # >= STRUCTURED_MIN_HARMONICS: the continuation uses the structured solve


@pytest.fixture(scope="module")
def case():
    gs = g.preset("table1").to_system()  # f0 = 1: the mesh is harmonic 20 of W
    W = gs.base_frequency(0.3)
    sol = g.solve_periodic(gs.system, W, N)
    hb = HBProblem(gs.system, HarmonicBasis(N))
    return gs, hb, W, sol.coefficients.ravel()


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_matrix_free_products_equal_the_matrices(case):
    _, hb, W, A = case
    _, jac, _, segs = hb.evaluate_structured_full(A, W)
    assert segs[0].starts.size >= 20  # many contact switches: T is far from diagonal
    Z = np.random.default_rng(0).standard_normal((jac.H, 3))
    Tp = jac.Tp[0]
    assert rel(jac.apply_Tp(0, Z), Tp @ Z) < 1e-12
    assert rel(jac.apply_Tp_transpose(0, Z), Tp.T @ Z) < 1e-12
    assert rel(jac.apply_S(Z), jac.S @ Z) < 1e-12


def test_structured_solves_equal_the_dense_ones(case):
    _, hb, W, A = case
    R, jac, JW, _ = hb.evaluate_structured_full(A, W)
    _, JA, JW_dense, _ = hb.evaluate(A, W)
    assert rel(JW, JW_dense) < 1e-12
    rng = np.random.default_rng(1)
    r = rng.standard_normal(A.size)
    assert rel(jac.solve(r), np.linalg.solve(JA, r)) < 1e-12
    c = rng.standard_normal(A.size)
    rhs = rng.standard_normal(A.size + 1)
    Z = np.block([[JA, JW[:, None]], [c[None], np.array([[0.3]])]])
    ref = np.linalg.solve(Z, rhs)
    assert rel(jac.solve_bordered(JW, c, 0.3, rhs), ref) < 1e-12
    # GMRES preconditioned by the factors of a neighbouring point's bordered matrix
    _, jac2, JW2, _ = hb.evaluate_structured_full(A * 1.002, W * 1.001)
    factor = jac2.bordered_factor(JW2, c, 0.3)
    info: dict = {}
    x = jac.solve_bordered(JW, c, 0.3, rhs, factor=factor, info=info)
    assert x is not None and 1 <= info["iterations"] <= 30
    assert rel(x, ref) < 1e-12
    # its own factors: converged in one or two iterations
    own = jac.bordered_factor(JW, c, 0.3)
    x = jac.solve_bordered(JW, c, 0.3, rhs, factor=own, info=info)
    assert info["iterations"] <= 2 and rel(x, ref) < 1e-12


def test_gmres_reports_failure_instead_of_a_poor_answer():
    rng = np.random.default_rng(2)
    A = np.eye(50) + rng.standard_normal((50, 50))
    b = rng.standard_normal(50)
    ident = np.array  # no preconditioning
    assert gmres(lambda v: A @ v, ident, b, maxiter=3) is None
    x = gmres(lambda v: A @ v, ident, b, maxiter=50)
    assert x is not None and np.linalg.norm(A @ x - b) <= 1e-13 * np.linalg.norm(b)
    assert np.array_equal(gmres(lambda v: A @ v, ident, np.zeros(50)), np.zeros(50))


@pytest.fixture(scope="module")
def preconditioned():
    """Preconditioning from N harmonics on (by default only with many more)."""
    saved = linsolve.PRECONDITION_MIN_HARMONICS
    linsolve.PRECONDITION_MIN_HARMONICS = N
    yield
    linsolve.PRECONDITION_MIN_HARMONICS = saved


@pytest.fixture(scope="module")
def branches(case, preconditioned):
    gs, _, _, _ = case
    Wa, Wb = gs.base_frequency(0.3), gs.base_frequency(0.31)
    pre = frequency_response(gs.system, Wa, Wb, N)
    anchored = Continuation._anchored
    Continuation._anchored = lambda self: False  # every structured solve direct
    try:
        direct = frequency_response(gs.system, Wa, Wb, N)
    finally:
        Continuation._anchored = anchored
    return gs, pre, direct


def test_preconditioned_branch_equals_the_direct_one(branches):
    _, pre, direct = branches
    assert len(pre.points) == len(direct.points) >= 20
    assert pre.stop_reason == direct.stop_reason
    for a, b in zip(pre.points, direct.points, strict=True):
        assert abs(a.lam - b.lam) <= 1e-10 * abs(b.lam)
        assert np.max(np.abs(a.A - b.A)) <= 1e-8 * np.max(np.abs(b.A))
        assert abs(a.stability.max_modulus - b.stability.max_modulus) <= 1e-8
    assert [s.kind for s in pre.special_points] == [s.kind for s in direct.special_points]


def test_structured_resume_takes_the_same_steps(branches, preconditioned):
    gs, pre, _ = branches
    Wa, Wb = gs.base_frequency(0.3), gs.base_frequency(0.31)
    records: list = []
    n_special = [0]

    def save(cont, p):
        records.append(state_record(cont, p, n_special[0]))
        n_special[0] = len(cont.special_points)

    full = frequency_response(gs.system, Wa, Wb, N, on_state=save)
    refs = [r["reference_index"] for r in records]
    assert None not in refs[1:] and len(set(refs[1:])) >= 2  # preconditioned; it moved
    k = len(records) // 2
    resume = {"points": [r["point"] for r in records[:k]],
              "special_points": [s for r in records[:k] for s in r["special"]],
              "next_ds": records[k - 1]["next_ds"], "stop_reason": None,
              "reference_index": records[k - 1]["reference_index"]}
    again = frequency_response(gs.system, Wa, Wb, N, resume=resume)
    assert len(again.points) == len(full.points) == len(pre.points)
    for a, b in zip(full.points, again.points, strict=True):
        assert a.lam == b.lam and np.array_equal(a.A, b.A)
        assert np.array_equal(a.tangent, b.tangent)


def test_parameter_problem_structured_linearisation_equals_the_dense_one(case):
    from geardyn.continuation.problem import ParameterProblem

    gs, _, W, A = case
    prob = ParameterProblem(gs.system.scaled_excitation, W, HarmonicBasis(N))
    R, jac, Jl = prob.linearize(A, 0.7)
    R_d, JA, Jl_d = prob.evaluate(A, 0.7)
    assert not isinstance(jac, np.ndarray)
    assert rel(R, R_d) < 1e-12 and np.array_equal(Jl, Jl_d)
    r = np.random.default_rng(3).standard_normal(A.size)
    assert rel(jac.solve(r), np.linalg.solve(JA, r)) < 1e-12
