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


@FUZZ
@given(base=st.sampled_from(VALID_BASES), edits=st.lists(
    st.tuples(st.integers(0, 12), st.sampled_from(["insert", "replace", "delete"]), token),
    max_size=3))
def test_perturbed_valid_command_lines(base, edits):
    argv = [a.replace("{out}", str(_WORK / f"p{next(_counter) % 5}")) for a in base]
    for position, action, tok in edits:
        if action == "insert":
            argv.insert(position % (len(argv) + 1), tok)
        elif argv:
            i = position % len(argv)
            if action == "replace":
                argv[i] = tok
            else:
                del argv[i]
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
