"""Fuzz the command line in process: any argument list exits 0, 2 or 3, never with a traceback,
and an error is exactly one line on stderr."""

from __future__ import annotations

import atexit
import contextlib
import io
import itertools
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import geardyn.harmonic.newton as newton
from geardyn.cli.main import main
from geardyn.harmonic.basis import HarmonicBasis

_WORK = Path(tempfile.mkdtemp(prefix="geardyn-fuzz-"))
atexit.register(shutil.rmtree, _WORK, ignore_errors=True)
_GOOD = _WORK / "good.toml"
_GOOD.write_text("[system]\nmass = [[1.0]]\ndamping = [[0.2]]\nstiffness = [[1.0]]\n"
                 "[[system.backlash]]\ncoordinate = [1.0]\nload = [1.0]\nhalf_gap = 0.5\n"
                 "[[system.forcing]]\ndof = 1\nharmonic = 1\ncos = 0.5\n")
_BAD = _WORK / "bad.toml"
_BAD.write_text("[system]\nmass = [[0.0]]\n")
_BLOCKER = _WORK / "blocker"
_BLOCKER.write_text("not a folder")
_counter = itertools.count()

VOCABULARY = [
    "solve", "check", "--omega", "0.3", "1.7", "-1", "0", "x", "nan", "inf", "1e400", "1e-300",
    "--out", "{out}", "{out}", str(_BLOCKER), str(_BLOCKER / "sub"), "--force",
    "--preset", "table1", "table9", "--config", str(_GOOD), str(_BAD), str(_WORK / "no.toml"),
    str(_WORK), "--set", "f0=0", "km=6e8", "km=abc", "km=-1", "z1=25", "z1=2.5", "kmm=3",
    "solver.tol=1e-8", "solver.method=aft", "system.mass=[[2.0]]", "system.backlash[1].half_gap=0",
    "system.backlash[3].half_gap=1", "solver.max_iterations=1", "=", "--harmonics", "3", "2.5",
    "--method", "aft", "exact", "newton", "--samples", "16", "--", "-", "--omega=0.5",
    "--set=f0=0", "--samp", "-h", "--version",
]

token = st.one_of(st.sampled_from(VOCABULARY), st.text(max_size=6))


@contextlib.contextmanager
def cheap_solver():
    """Keep every fuzzed solve cheap: at most 4 harmonics, whatever the arguments ask for."""
    real = newton.solve_periodic

    def capped(system, omega, basis=None, options=None, *args, **kwargs):
        if isinstance(basis, HarmonicBasis) and basis.n_harmonics > 4:
            basis = HarmonicBasis(4, basis.subharmonic)
        return real(system, omega, basis, options, *args, **kwargs)

    newton.solve_periodic = capped
    try:
        yield
    finally:
        newton.solve_periodic = real


def run_captured(argv):
    out, err = io.StringIO(), io.StringIO()
    # a fuzzed relative --out must land in the scratch folder, not in the repository
    with contextlib.chdir(_WORK), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def check_outcome(argv, code, err):
    assert code in (0, 2, 3), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    problems = [line for line in err.splitlines() if not line.startswith("geardyn: warning: ")]
    if "--progress" in argv:  # a progress bar asked for: its lines are on stderr too
        problems = [line for line in problems if line.startswith("geardyn: ")]
    if code == 0:
        assert problems == [], (argv, err)
    else:
        kind = "error" if code == 2 else "numerical failure"
        assert len(problems) == 1 and problems[0].startswith(f"geardyn: {kind}: "), (argv, err)


FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@FUZZ
@given(st.lists(token, max_size=10))
def test_random_argument_lists(tokens):
    out = str(_WORK / f"out{next(_counter) % 5}")  # a few shared folders: exercises the guard
    argv = [t.replace("{out}", out) for t in tokens]
    with cheap_solver():
        code, _, err = run_captured(argv)
    check_outcome(argv, code, err)


option_values = st.sampled_from(["0.3", "2", "-1", "x", "", "1e5", "f0=0", "aft", "table1"])


@FUZZ
@given(command=st.sampled_from(["solve", "check"]),
       options=st.lists(st.tuples(st.sampled_from(["--omega", "--set", "--harmonics", "--method",
                                                   "--samples", "--preset", "--config"]),
                                  st.one_of(option_values, st.text(max_size=8))), max_size=5),
       config=st.sampled_from([None, str(_GOOD), str(_BAD)]))
def test_structured_argument_lists(command, options, config):
    argv = [command]
    if config:
        argv += ["--config", config]
    for name, value in options:
        argv += [name, value]
    if command == "solve":
        argv += ["--out", str(_WORK / f"s{next(_counter) % 5}"), "--force"]
    with cheap_solver():
        code, _, err = run_captured(argv)
    check_outcome(argv, code, err)


VALID_BASES = [
    ["solve", "--config", str(_GOOD), "--omega", "1.3", "--out", "{out}", "--force"],
    ["solve", "--preset", "table1", "--set", "f0=0", "--omega", "0.3", "--out", "{out}",
     "--force"],
    ["check", "--preset", "table1"],
    ["check", str(_GOOD)],
]


def _apply_edits(argv: list[str], edits) -> None:
    """Insert, replace or delete tokens of ``argv`` in place (positions wrap around)."""
    for position, action, tok in edits:
        if action == "insert":
            argv.insert(position % (len(argv) + 1), tok)
        elif argv:
            i = position % len(argv)
            if action == "replace":
                argv[i] = tok
            else:
                del argv[i]


@FUZZ
@given(base=st.sampled_from(VALID_BASES), edits=st.lists(
    st.tuples(st.integers(0, 12), st.sampled_from(["insert", "replace", "delete"]), token),
    max_size=3))
def test_perturbed_valid_command_lines(base, edits):
    argv = [a.replace("{out}", str(_WORK / f"p{next(_counter) % 5}")) for a in base]
    _apply_edits(argv, edits)
    with cheap_solver():
        code, _, err = run_captured(argv)
    check_outcome(argv, code, err)


@pytest.mark.parametrize("argv", [
    ["solve", "--config", str(_GOOD), "--omega", "1.3", "--out", str(_WORK / "ok"), "--force"],
    ["solve", "--preset", "table1", "--set", "f0=0", "--omega", "0.3", "--harmonics", "3",
     "--out", str(_WORK / "ok2"), "--force"],
])
def test_fuzz_vocabulary_can_succeed(argv):
    # guards against a fuzz test that only ever exercises the error paths
    with cheap_solver():
        code, _, err = run_captured(argv)
    assert code == 0, err


# ---- every subcommand -------------------------------------------------------------------------

import geardyn.analysis.poincare as poincare_module  # noqa: E402
import geardyn.integrate as integrate_module  # noqa: E402
import geardyn.studies.attractors as basins_module  # noqa: E402
import geardyn.sweeps.executor as executor_module  # noqa: E402

_OSC = _WORK / "osc.toml"
_OSC.write_text("[system]\nmass = [[1.0]]\ndamping = [[0.1]]\nstiffness = [[0.0]]\n"
                "[[system.backlash]]\ncoordinate = [1.0]\nload = [1.0]\nhalf_gap = 1.0\n"
                "[[system.forcing]]\ndof = 1\nharmonic = 0\ncos = 0.2\n"
                "[[system.forcing]]\ndof = 1\nharmonic = 1\ncos = 0.2\n")

COMMANDS = ["solve", "check", "simulate", "compare", "bifurcation", "basins", "plot"]
EVERY_VOCABULARY = [
    *COMMANDS, "--omega", "0.5", "0.3", "-1", "0", "x", "nan", "1e400", "--out", "{out}",
    "{out}", str(_BLOCKER), "--force", "--preset", "table1", "--config", str(_OSC), str(_GOOD),
    str(_BAD), str(_WORK / "no.toml"), "--set", "f0=0", "ct1=0", "km=abc",
    "system.damping=[[0.0]]", "solver.aft_samples=5", "--harmonics", "3", "--method", "aft",
    "newmark", "reference-", "--periods", "--transient", "--record", "--record-every",
    "--steps-per-period", "--samples-per-period", "2", "4", "16", "--x0", "--v0", "1,2",
    "--x0=-1", "--tol", "1e-6", "2", "--max-periods", "--param", "omega", "c0",
    "system.damping[1][1]", "system.mass[2][2]", "--from", "--to", "0.45", "0.5", "--steps",
    "--mode", "up", "down", "fresh", "--runs", "--seed", "--spread", "--jobs", "1", "0",
    "--scheduler", "nowhere", "--chunk-size", "--grid", "2x2", "3x0", "--x-range", "1,2",
    "2,1", "--v-range=-0.1,0.1", "--dof", "--match-tol", "--no-hb", "--no-lyapunov",
    "--period-tol", "--max-period", "--lyapunov-tol", "--progress", "--no-progress",
    str(_WORK / "out0"), str(_WORK / "out1"), "--", "-h",
]
every_token = st.one_of(st.sampled_from(EVERY_VOCABULARY), st.text(max_size=6))


@contextlib.contextmanager
def cheap_everything():
    """Every fuzzed run stays small whatever the arguments ask for: at most 4 harmonics, a few
    integrated periods, a 2 x 2 basin grid, a few Newmark periods to settle, no process
    pool (the executor options are still validated by the real code)."""
    real = (integrate_module.steady_state, integrate_module.simulate,
            poincare_module.RecordSettings,
            basins_module.BasinPlan, executor_module.make_executor)

    def steady_state(*args, **kwargs):
        kwargs["max_periods"] = min(kwargs.get("max_periods", 30), 30)
        return real[0](*args, **kwargs)

    def simulate(system, W, periods, *args, transient_periods=0, **kwargs):
        return real[1](system, W, min(periods, 3), *args,
                       transient_periods=min(transient_periods, 2), **kwargs)

    def record_settings(*, transient=300, record=100, **kwargs):
        return real[2](transient=min(transient, 6), record=max(4, min(record, 6)), **kwargs)

    def basin_plan(system, W, x_values, v_values, *args, **kwargs):
        return real[3](system, W, tuple(x_values)[:2], tuple(v_values)[:2], *args, **kwargs)

    def make_executor(*args, **kwargs):
        real[4](*args, **kwargs).close()  # validates (and never connects: no '://' in vocab)
        return executor_module.SerialExecutor()

    (integrate_module.steady_state, integrate_module.simulate, poincare_module.RecordSettings,
     basins_module.BasinPlan, executor_module.make_executor) = (
        steady_state, simulate, record_settings, basin_plan, make_executor)
    try:
        with cheap_solver():
            yield
    finally:
        (integrate_module.steady_state, integrate_module.simulate, poincare_module.RecordSettings,
         basins_module.BasinPlan, executor_module.make_executor) = real


EVERY = settings(max_examples=60, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@EVERY
@given(command=st.sampled_from(COMMANDS), tokens=st.lists(every_token, max_size=10))
def test_random_argument_lists_of_every_subcommand(command, tokens):
    out = str(_WORK / f"e{next(_counter) % 4}")
    argv = [command, *(t.replace("{out}", out) for t in tokens)]
    with cheap_everything():
        code, _, err = run_captured(argv)
    check_outcome(argv, code, err)


EVERY_BASES = [
    ["simulate", "--config", str(_OSC), "--omega", "0.5", "--periods", "3",
     "--steps-per-period", "64", "--out", "{out}", "--force"],
    ["simulate", "--preset", "table1", "--set", "f0=0", "--omega", "0.3", "--periods", "2",
     "--steps-per-period", "64", "--transient", "1", "--out", "{out}", "--force"],
    ["compare", "--config", str(_OSC), "--omega", "0.5", "--harmonics", "4",
     "--steps-per-period", "64", "--out", "{out}", "--force"],
    ["bifurcation", "--config", str(_OSC), "--param", "omega", "--from", "0.45", "--to", "0.5",
     "--steps", "2", "--steps-per-period", "64", "--jobs", "1", "--out", "{out}", "--force"],
    ["basins", "--config", str(_OSC), "--omega", "0.5", "--grid", "2x2", "--steps-per-period",
     "64", "--jobs", "1", "--out", "{out}", "--force"],
    ["plot", "{out}"],
    ["check", "--config", str(_OSC)],
]


@EVERY
@given(base=st.sampled_from(EVERY_BASES), edits=st.lists(
    st.tuples(st.integers(0, 16), st.sampled_from(["insert", "replace", "delete"]),
              every_token), max_size=3))
def test_perturbed_command_lines_of_every_subcommand(base, edits):
    argv = [a.replace("{out}", str(_WORK / f"q{next(_counter) % 4}")) for a in base]
    _apply_edits(argv, edits)
    with cheap_everything():
        code, _, err = run_captured(argv)
    check_outcome(argv, code, err)


@pytest.mark.parametrize("base", EVERY_BASES[:5], ids=lambda b: b[0])
def test_every_subcommand_base_line_succeeds(base):
    # guards against fuzzing only the error paths (and against the patches breaking runs)
    argv = [a.replace("{out}", str(_WORK / f"ok-{base[0]}-{len(base)}")) for a in base]
    with cheap_everything():
        code, _, err = run_captured(argv)
    assert code == 0, err
    assert run_captured(["plot", argv[argv.index("--out") + 1]])[0] == 0
