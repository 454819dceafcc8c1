"""The NumPy kernels against the compiled ones, and the rule that picks between them.

The two implementations are written independently (loops in numba, whole-array operations
in NumPy), so their agreement to round-off on random inputs checks both.
"""

from __future__ import annotations

import importlib
import inspect
import os
import subprocess
import sys

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.start import solve_periodic
from geardyn.errors import ConfigError
from geardyn.harmonic import _kernels as kb
from geardyn.harmonic import _kernels_np as kp
from geardyn.harmonic import kernels
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.residual import HBProblem
from geardyn.stability import floquet

RNG = np.random.default_rng(20261216)


def _signal(degree: int, scale: float = 1.0) -> np.ndarray:
    """One-sided coefficients of a random real signal (decaying harmonics)."""
    c = (RNG.standard_normal(degree + 1) + 1j * RNG.standard_normal(degree + 1)) * scale
    c /= (1.0 + np.arange(degree + 1)) ** 1.5
    c[0] = c[0].real
    return c


def _samples(c: np.ndarray, n_grid: int) -> np.ndarray:
    return np.fft.irfft(kb.spectrum(c, n_grid), n_grid)


def _close(a, b, tol=1e-12):
    a = np.asarray(a)
    b = np.asarray(b)
    assert a.shape == b.shape
    scale = max(float(np.max(np.abs(a), initial=0.0)), 1.0)
    assert float(np.max(np.abs(a - b), initial=0.0)) <= tol * scale


def test_numpy_module_has_every_compiled_kernel_with_its_signature():
    public = [n for n, f in vars(kb).items()
              if not n.startswith("_") and hasattr(f, "py_func")]
    assert len(public) >= 20
    for name in public:
        assert hasattr(kp, name), name
        assert (inspect.signature(getattr(kp, name)).parameters.keys()
                == inspect.signature(kb.__dict__[name].py_func).parameters.keys()), name


@pytest.mark.parametrize("degree", [1, 3, 15, 40])
@pytest.mark.parametrize("half_gap", [0.0, 0.3])
def test_segments_and_indicators_agree(degree, half_gap):
    for _ in range(5):
        c = _signal(degree)
        c[0] = 0.2 * RNG.standard_normal()
        d = _samples(c, 256)
        for level in (0.0, half_gap, -half_gap):
            _close(kb.crossings(c, d, level), kp.crossings(c, d, level), 1e-12)
        s1, st1 = kb.contact_segments(c, d, half_gap)
        s2, st2 = kp.contact_segments(c, d, half_gap)
        _close(s1, s2, 1e-12)
        assert np.array_equal(st1, st2)
        kmax = 2 * degree + 3
        for a, b in zip(kb.indicators(c, d, half_gap, kmax), kp.indicators(c, d, half_gap, kmax),
                        strict=True):
            _close(a, b, 1e-12)
        for state in (1, 0, -1):
            _close(kb.indicator_coefficients(s1, st1, state, kmax),
                   kp.indicator_coefficients(s1, st1, state, kmax), 1e-13)


def test_roots_where_newton_leaves_its_cell_are_found_by_the_safeguard(monkeypatch):
    # u = cos(t - t*) - a with its maximum t* at 0.3 of a grid cell and u barely positive at
    # the cell's start: the linear interpolant starts Newton where the slope points back
    # out of the cell (to the other root, just before it); the cell's own root is at 0.6
    h = 2 * np.pi / 256
    lo = 10 * h
    t_star = lo + 0.3 * h
    a = np.cos(0.3 * h) - 1e-7
    c = np.array([-a, 0.5 * np.exp(-1j * t_star)])
    d = _samples(c, 256)
    calls = []
    original = kp._safeguarded
    monkeypatch.setattr(kp, "_safeguarded", lambda *args: calls.append(1) or original(*args))
    roots_p = kp.crossings(c, d, 0.0)
    assert calls  # the fallback ran
    exact = np.sort(np.mod([t_star - np.arccos(a), t_star + np.arccos(a)], 2 * np.pi))
    _close(roots_p, exact, 1e-12)
    _close(kb.crossings(c, d, 0.0), roots_p, 1e-12)


@pytest.mark.parametrize("dk", [0, 2])
def test_dead_zone_and_products_agree(dk):
    N = 12
    for _ in range(5):
        u = _signal(N + 3, 1.5)
        k = _signal(dk, 0.2)
        k[0] = 1.0
        d = _samples(u, 256)
        for a, b in zip(kb.dead_zone(u, k, d, 0.4, N), kp.dead_zone(u, k, d, 0.4, N),
                        strict=True):
            _close(a, b, 1e-12)
        ur = kb.to_real(u, N + 3)
        _close(kp.to_real(u, N + 3), ur, 0)
        _close(kp.to_complex(ur), kb.to_complex(ur), 0)
        for a, b in zip(kb.dead_zone_real(ur, k, d, 0.4, N),
                        kp.dead_zone_real(ur, k, d, 0.4, N), strict=True):
            _close(a, b, 1e-12)
        for kmax in (0, 5, 40):
            _close(kb.product(u, k, kmax), kp.product(u, k, kmax), 1e-13)


def test_matrices_agree():
    N = 9
    H = 2 * N + 1
    c = _signal(2 * N)
    _close(kb.real_product_matrix(c, N), kp.real_product_matrix(c, N), 1e-14)
    _close(kb.shifted_product_matrix(c, N, 0.7), kp.shifted_product_matrix(c, N, 0.7), 1e-14)
    g_ = _signal(N)
    T = RNG.standard_normal((H, H))
    o1, o2 = np.empty((H, H)), np.empty((H, H))
    kb.diag_times(g_, T, o1)
    kp.diag_times(g_, T, o2)
    _close(o1, o2, 1e-14)
    n = 3
    K, C, M = (RNG.standard_normal((n, n)) for _ in range(3))
    for ne in (0, 1, 2):
        loadws = RNG.standard_normal((ne, n, n))
        Ts = RNG.standard_normal((ne, H, H))
        _close(kb.assemble_dense(K, C, M, 0.8, N, loadws, Ts),
               kp.assemble_dense(K, C, M, 0.8, N, loadws, Ts), 1e-14)
    X = RNG.standard_normal((n, H))
    for a, b in zip(kb.linear_apply(K, C, M, 0.8, X), kp.linear_apply(K, C, M, 0.8, X),
                    strict=True):
        _close(a, b, 1e-14)
    w = RNG.standard_normal(n)
    off = RNG.standard_normal(H + 4)
    _close(kb.element_u(X, w, off), kp.element_u(X, w, off), 1e-15)
    for a, b in zip(kb.element_u_spectrum(X, w, off, 64), kp.element_u_spectrum(X, w, off, 64),
                    strict=True):
        _close(a, b, 1e-15)
    Z = RNG.standard_normal((n * H, n * H))
    col, row, rhs = (RNG.standard_normal(n * H + k) for k in (0, 0, 1))
    _close(kb.bordered_solve(Z, col, row, 0.3, rhs), kp.bordered_solve(Z, col, row, 0.3, rhs),
           1e-10)


def test_extremes_agree_with_a_fine_grid():
    for degree in (1, 4, 20):
        c = _signal(degree)
        x = _samples(c, 64)
        lo_b, hi_b = kb.extremes(c, x)
        lo_p, hi_p = kp.extremes(c, x)
        fine = _samples(c, 1 << 16)
        assert abs(lo_p - lo_b) <= 1e-13 and abs(hi_p - hi_b) <= 1e-13
        assert lo_p <= fine.min() + 1e-12 and hi_p >= fine.max() - 1e-12
        assert fine.min() - lo_p < 1e-6 and hi_p - fine.max() < 1e-6  # grid error


def test_fused_evaluation_and_schedule_agree_on_a_gear_pair():
    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    W = gs.base_frequency(0.25)
    prob = HBProblem(gs.system, HarmonicBasis(15))
    sol = solve_periodic(gs.system, W, 15)
    A = np.asarray(sol.coefficients).ravel()
    A = A + 1e-3 * RNG.standard_normal(A.size)  # off the solution: R is not round-off
    X = np.array(prob.split(A))
    e = prob.elements[0]
    nu = float(prob.basis.frequency(W))
    P, dP = prob._forcing_pair(W)
    outs = []
    for kn in (kb, kp):
        u, spec = kn.element_u_spectrum(X, e.coordinate, prob._offsets[0], prob.root_grid)
        outs.append(kn.dense_single(X, u, np.fft.irfft(spec, prob.root_grid), prob._kc[0],
                                    e.half_gap, e.load, prob._loadw[0], prob._K, prob._C,
                                    prob._M, nu, 1.0, P, dP))
    for a, b in zip(*outs, strict=True):
        _close(a, b, 1e-12)
    starts, states = outs[0][3], outs[0][4]
    for gap in (1e-13, 1e-3):
        t1, c1 = kb.schedule_single(starts, states, nu, sol.period, gap)
        t2, c2 = kp.schedule_single(starts, states, nu, sol.period, gap)
        _close(t1, t2, 1e-15)
        assert np.array_equal(c1, c2)


def test_grid_basis_samples_as_the_fft_does():
    from geardyn.harmonic.exact import grid_basis

    for degree, n_grid in ((1, 64), (15, 256), (40, 1024)):
        c = _signal(degree)
        real = kp.to_real(c, degree)
        B = grid_basis(real.size, n_grid)
        ref = _samples(c, n_grid)
        for kn in (kb, kp):
            _close(kn.sample_real(real, B), ref, 1e-14)
        lo, hi = kb.extremes(c, ref)
        for kn in (kb, kp):
            lo2, hi2 = kn.extremes_real(real, B)
            assert abs(lo2 - lo) <= 1e-13 and abs(hi2 - hi) <= 1e-13


def test_one_call_evaluation_is_the_two_call_one():
    """``evaluate_single`` (u sampled by ``grid_basis``) against ``element_u_spectrum``,
    ``irfft`` and ``dense_single``, on both kernel sets."""
    from geardyn.harmonic.exact import grid_basis

    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    W = gs.base_frequency(0.25)
    prob = HBProblem(gs.system, HarmonicBasis(15))
    sol = solve_periodic(gs.system, W, 15)
    A = np.asarray(sol.coefficients).ravel() + 1e-3 * RNG.standard_normal(sol.coefficients.size)
    X = np.array(prob.split(A))
    e = prob.elements[0]
    nu = float(prob.basis.frequency(W))
    P, dP = prob._forcing_pair(W)
    off = prob._offsets[0]
    common = (prob._kc[0], e.half_gap, e.load, prob._loadw[0], prob._K, prob._C, prob._M, nu,
              1.0, P, dP)
    u, spec = kb.element_u_spectrum(X, e.coordinate, off, prob.root_grid)
    ref = kb.dense_single(X, u, np.fft.irfft(spec, prob.root_grid), *common)
    B = grid_basis(off.size, prob.root_grid)
    for kn in (kb, kp):
        out = kn.evaluate_single(X, e.coordinate, off, B, *common)
        for a, b in zip(out, ref, strict=True):
            _close(a, b, 1e-12)


def test_many_harmonics_sample_by_fft_with_the_same_results():
    """Beyond ``SAMPLE_MATRIX_MAX`` the library samples ``u`` by FFT (two calls); the one-call
    evaluation with the sampling matrix forced gives the same residual and Jacobian, and
    the extremes agree too."""
    from geardyn.harmonic import exact
    from geardyn.harmonic.solution import _extremes

    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    W = gs.base_frequency(0.25)
    small, large = HBProblem(gs.system, HarmonicBasis(15)), HBProblem(gs.system, HarmonicBasis(40))
    assert small._root_basis is not None and large._root_basis is None
    sol = solve_periodic(gs.system, W, 40)
    A = np.asarray(sol.coefficients).ravel() + 1e-3 * RNG.standard_normal(sol.coefficients.size)
    R, JA, JW, segs = large.evaluate(A, W)
    X = np.array(large.split(A))
    e = large.elements[0]
    P, dP = large._forcing_pair(W)
    B = exact.grid_basis(large._offsets[0].size, large.root_grid)
    ref = kb.evaluate_single(X, e.coordinate, large._offsets[0], B, large._kc[0], e.half_gap,
                             e.load, large._loadw[0], large._K, large._C, large._M,
                             float(large.basis.frequency(W)), 1.0, P, dP)
    for a, b in zip((R, JA, JW, segs[0].starts, segs[0].states), ref, strict=True):
        _close(a, b, 1e-12)
    real = sol.element_u_coefficients(0)
    degree = (real.size - 1) // 2
    assert exact.sampling_matrix(real.size, 16 * 64) is None
    lo, hi = _extremes(real)
    lo2, hi2 = kb.extremes_real(real, exact.grid_basis(real.size, 1 << int(np.ceil(np.log2(
        max(64, 16 * degree))))))
    assert abs(lo - lo2) <= 1e-13 and abs(hi - hi2) <= 1e-13


@pytest.mark.parametrize("omega", [0.25, 0.3, 0.45])
def test_one_call_monodromy_is_the_chained_exponentials(omega):
    """``monodromy_single`` against the general path (``contact_schedule``, one
    exponential per interval, chained), on both kernel sets."""
    fl = importlib.import_module("geardyn.stability.floquet")  # the package exports floquet()

    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    sol = solve_periodic(gs.system, gs.base_frequency(omega), 15)
    sched = fl.contact_schedule(sol)
    assert sched.n_intervals >= 1
    ref = fl._chain(fl._exact_factors(sol.system, sol.omega, sched))
    seg = sol.contact_segments(0)
    dec = fl._single_element_states(sol.system)
    assert dec is not None
    nu = float(sol.basis.frequency(sol.omega))
    for kn in (kb, kp):
        phi = kn.monodromy_single(np.asarray(seg.starts, dtype=float),
                                  np.asarray(seg.states, dtype=np.int8), nu, sol.period,
                                  1e-13, *dec)
        _close(phi, ref, 1e-12)
    _close(fl.monodromy(sol), ref, 1e-12)


def test_whole_solution_and_floquet_multipliers_agree_between_kernels():
    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    W = gs.base_frequency(0.3)
    results = {}
    for choice in ("numba", "numpy"):
        with kernels.using(choice):
            sol = solve_periodic(gs.system, W, 15)
            assert HBProblem(gs.system, HarmonicBasis(15)).kernel_backend == choice
            results[choice] = (np.asarray(sol.coefficients),
                               floquet(sol).multipliers, sol.impact(0).regime)
    (a1, m1, r1), (a2, m2, r2) = results["numba"], results["numpy"]
    _close(a1, a2, 1e-10)
    assert np.max(np.abs(np.sort_complex(m1) - np.sort_complex(m2))) < 1e-9
    assert r1 == r2


@pytest.mark.parametrize("compiled_ahead", [True, False])
def test_selection_rule_and_overrides(monkeypatch, compiled_ahead):
    from geardyn import aot

    monkeypatch.delenv(kernels.ENV, raising=False)
    if compiled_ahead:
        kc = aot.kernels("hb")
        assert kc is not None, "the compiled extension is missing or stale: pip install -e ."
    else:  # an installation without it (no C compiler, an edited kernel): the JIT module
        monkeypatch.setitem(aot._loaded, "hb", None)
        kc = kb
    assert kernels.select(3) is kc  # the library: compiled, whatever the size
    with kernels.command_defaults():  # a console command: auto
        assert kernels.policy() == "auto"
        # with the extension there is no start-up to spare: compiled at every size
        assert kernels.select(kernels.NUMPY_MAX_HARMONICS) is (kc if compiled_ahead else kp)
        assert kernels.select(kernels.NUMPY_MAX_HARMONICS + 1) is kc
        with kernels.using("numba"):  # e.g. the paper pipeline around its stages
            with kernels.command_defaults():  # a stage run by main() keeps it
                assert kernels.select(3) is kc
            with kernels.using("numpy"):
                assert kernels.select(500) is kp
    assert kernels.select(3) is kc
    monkeypatch.setenv(kernels.ENV, "numpy")
    assert kernels.select(300) is kp
    with kernels.command_defaults():  # the environment variable wins over auto
        assert kernels.select(300) is kp
    monkeypatch.setenv(kernels.ENV, "fortran")
    with pytest.raises(ConfigError, match="GEARDYN_KERNELS: must be one of auto, numba, numpy"):
        kernels.select(3)
    with pytest.raises(ConfigError, match="kernels: must be one of"):
        with kernels.using("gpu"):
            pass


def test_bad_kernels_variable_is_a_one_line_usage_error(monkeypatch, capsys):
    from geardyn.cli.main import main

    monkeypatch.setenv(kernels.ENV, "gpu")
    assert main(["frc", "--preset", "paper", "--from", "0.2", "--to", "0.3",
                 "--out", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["geardyn: error: GEARDYN_KERNELS: must be one of auto, numba, numpy "
                   "(got 'gpu')"]


def test_small_frc_command_runs_without_numba(tmp_path):
    code = (
        "import sys\n"
        "from geardyn.cli.main import main\n"
        "rc = main(['frc', '--preset', 'paper', '--from', '0.2', '--to', '0.3', "
        "'--harmonics', '15', '--out', sys.argv[1]])\n"
        "print(rc, 'numba' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != kernels.ENV}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "o")], env=env,
                         capture_output=True, text=True, check=True).stdout.split()
    assert out[-2:] == ["0", "False"]
    assert (tmp_path / "o" / "frc.csv").exists()


@pytest.mark.parametrize("case", ["gear_pair", "two_dof_gap", "forced_dead_zone"])
def test_whole_curves_agree_between_kernels(case):
    """The continuation takes the same steps on both kernel sets: same points, same special
    points (kinds, located or not, frequencies), same stability."""
    from geardyn.continuation.frc import frequency_response
    from geardyn.io.config import loads_config
    from oscillators import OSC_TOML

    if case == "gear_pair":
        gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
        system, span, N = gs.system, (gs.base_frequency(0.05), gs.base_frequency(0.6)), 15
    elif case == "two_dof_gap":
        system = loads_config(TWO_DOF_GAP).system
        span, N = (0.5, 3.0), 15
    else:
        system, span, N = loads_config(OSC_TOML).system, (0.3, 2.5), 12
    curves = {}
    for choice in ("numba", "numpy"):
        with kernels.using(choice):
            curves[choice] = frequency_response(system, *span, N)
    a, b = curves["numba"], curves["numpy"]
    assert len(a.points) == len(b.points) > 20
    _close(a.lam, b.lam, 1e-9)
    _close(a.amplitude(), b.amplitude(), 1e-9)
    assert [p.stability.stable for p in a.points] == [p.stability.stable for p in b.points]
    sa = [(s.kind, s.located) for s in a.special_points]
    assert sa == [(s.kind, s.located) for s in b.special_points] and sa
    _close([s.omega for s in a.special_points], [s.omega for s in b.special_points], 1e-8)


#: two unit masses on ground springs 1 and 1.5 coupled by a backlash spring (bench_toolbox)
TWO_DOF_GAP = """
[system]
mass = [[1.0, 0.0], [0.0, 1.0]]
damping = [[0.03, 0.0], [0.0, 0.03]]
stiffness = [[1.0, 0.0], [0.0, 1.5]]
[[system.backlash]]
coordinate = [1.0, -1.0]
load = [1.0, -1.0]
stiffness = 1.0
half_gap = 0.1
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.1
"""
