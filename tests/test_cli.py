"""The ``geardyn`` command line in process: solve end to end, check, exit codes, errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from geardyn.cli import main as cli_main
from geardyn.cli.main import main

GENERIC = textwrap.dedent("""
    [system]
    mass = [[1.0]]
    damping = [[0.1]]
    stiffness = [[0.0]]
    [[system.backlash]]
    coordinate = [1.0]
    load = [1.0]
    stiffness = 1.0
    half_gap = 1.0
    stiffness_variation = [{harmonic = 1, cos = 0.2, sin = 0.0}]
    offset = [{harmonic = 0, cos = 0.0}]
    [[system.forcing]]
    dof = 1
    harmonic = 0
    cos = 0.1
    [[system.forcing]]
    dof = 1
    harmonic = 1
    cos = 0.3
""")

GEAR = ["--preset", "table1", "--set", "f0=0"]
OUTPUTS = {"run.json", "solution.json", "waveform.csv", "waveform.png", "solution.nc",
           "config.toml"}


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err, kind="error"):
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"geardyn: {kind}: "), err
    assert "Traceback" not in err


@pytest.fixture(autouse=True)
def _scratch_cwd(tmp_path, monkeypatch):
    # any relative path a test (or a bug) writes lands in the test's folder, not the repo
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def generic_config(tmp_path):
    path = tmp_path / "one_dof.toml"
    path.write_text(GENERIC)
    return path


# -- solve end to end --------------------------------------------------------------------------


def test_solve_gear_pair(tmp_path, capsys):
    out = tmp_path / "gear"
    code, stdout, err = run(["solve", *GEAR, "--omega", "0.3", "--out", out], capsys)
    assert code == 0, err
    assert OUTPUTS <= {p.name for p in out.iterdir()}
    lines = (out / "waveform.csv").read_text().splitlines()
    assert lines[0].startswith("tau,x1,x2,q,dte_m")
    assert len(lines) == 1 + 1024
    data = np.loadtxt(out / "waveform.csv", delimiter=",", skiprows=1)
    header = lines[0].split(",")
    col = {name: data[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["q"], col["x1"] - col["x2"], atol=1e-12)
    np.testing.assert_allclose(col["dte_m"], 1e-5 * col["q"], rtol=1e-12)
    period = 2 * np.pi / 6.0  # W = z1 omega = 6 without torque fluctuation
    assert col["tau"][0] == 0.0 and col["tau"][-1] == pytest.approx(period * 1023 / 1024)

    sol = json.loads((out / "solution.json").read_text())
    assert sol["omega"] == 0.3 and sol["omega_base"] == pytest.approx(6.0)
    assert sol["omega_mesh"] == pytest.approx(6.0) and sol["mesh_harmonic"] == 1
    assert sol["converged"] is True and sol["residual"] < 1e-9 and sol["iterations"] >= 1
    assert sol["n_harmonics"] == 15 and len(sol["harmonic_numbers"]) == 31
    assert set(sol["coefficients"]) == {"x1", "x2"} and len(sol["coefficients"]["x1"]) == 31
    assert sol["elements"][0]["regime"] in {"no_impact", "single_sided", "double_sided",
                                            "no_contact"}
    assert sol["parameters"]["gear"]["f0"] == 0.0 and sol["parameters"]["gear"]["km"] == 5e8
    assert sol["solver"]["harmonics"] == 15 and "geardyn solve" in sol["command_line"]
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and set(manifest["outputs"]) == OUTPUTS - {"run.json"}
    assert "converged" in stdout and "wrote" in stdout


def test_solve_generic_system(tmp_path, capsys, generic_config):
    out = tmp_path / "generic"
    code, _, err = run(["solve", "--config", generic_config, "--omega", "0.8", "--out", out,
                        "--samples", "2048", "--harmonics", "10"], capsys)
    assert code == 0, err
    lines = (out / "waveform.csv").read_text().splitlines()
    assert lines[0].split(",")[:3] == ["tau", "x1", "q1"] and len(lines) == 1 + 2048
    sol = json.loads((out / "solution.json").read_text())
    assert sol["omega_mesh"] is None and sol["mesh_harmonic"] is None
    assert sol["omega_base"] == 0.8 and sol["n_harmonics"] == 10
    assert sol["parameters"]["system"]["backlash"][0]["half_gap"] == 1.0


def test_solution_netcdf_is_self_describing(tmp_path, capsys):
    from geardyn.io.store import read_netcdf

    out = tmp_path / "nc"
    assert run(["solve", *GEAR, "--omega", "0.3", "--out", out], capsys)[0] == 0
    ds = read_netcdf(out / "solution.nc")
    assert ds["x"].shape == (2, 1024) and ds["coefficients"].shape == (2, 31)
    assert list(ds["harmonic_number"].values[:3]) == [0, 1, 1]
    assert ds["dte_m"].attrs["units"] == "m"
    assert json.loads(ds.attrs["parameters"])["gear"]["f0"] == 0.0
    assert json.loads(ds.attrs["solver"])["harmonics"] == 15
    assert ds.attrs["geardyn_version"] and "--omega 0.3" in ds.attrs["command_line"]
    assert ds.attrs["converged"] == 1


def test_resolved_config_reruns_the_same_problem(tmp_path, capsys):
    out = tmp_path / "a"
    assert run(["solve", *GEAR, "--set", "km=6e8", "--omega", "0.3", "--out", out], capsys)[0] == 0
    again = tmp_path / "b"
    code, _, err = run(["solve", "--config", out / "config.toml", "--omega", "0.3", "--out",
                        again], capsys)
    assert code == 0, err
    a = json.loads((out / "solution.json").read_text())
    b = json.loads((again / "solution.json").read_text())
    assert a["coefficients"] == b["coefficients"]


def test_rerun_resumes_and_other_run_needs_force(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["solve", *GEAR, "--omega", "0.3", "--out", out]
    assert run(base, capsys)[0] == 0
    assert run(base, capsys)[0] == 0  # same run: resumes in place
    assert json.loads((out / "run.json").read_text())["resumed"] is True
    code, _, err = run(["solve", *GEAR, "--omega", "0.4", "--out", out], capsys)
    assert code == 2 and "--force" in err
    assert_one_line_error(err)
    assert json.loads((out / "solution.json").read_text())["omega"] == 0.3  # untouched
    code, _, err = run(["solve", *GEAR, "--omega", "0.4", "--out", out, "--force"], capsys)
    assert code == 0, err
    assert json.loads((out / "solution.json").read_text())["omega"] == 0.4


# -- bad input: exit 2, one line, nothing written ---------------------------------------------


@pytest.mark.parametrize("argv, needle", [
    ([], "missing command"),
    (["bogus"], "invalid choice: 'bogus'"),
    (["solve"], "required: --omega, --out"),
    (["solve", "--omega", "0.3"], "required: --out"),
    (["solve", "--omega", "abc", "--out", "{out}"], "--omega: must be a number (got 'abc')"),
    (["solve", "--omega", "-1", "--out", "{out}"], "--omega: must be a finite number > 0"),
    (["solve", "--omega", "nan", "--out", "{out}"], "--omega: must be a finite number"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--frobnicate"],
     "unrecognized arguments: --frobnicate"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--set", "km=abc"],
     "--set km=abc: gear.km: must be a number in N/m"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--set", "km=-1"],
     "gear.km: must be a finite number > 0 in N/m (got -1.0)"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--set", "kmm=1"],
     "'kmm' is not a gear parameter (did you mean km?"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--set", "nonsense"],
     "--set nonsense: must be NAME=VALUE"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--preset", "table9"],
     "preset: must be one of table1, paper (got 'table9')"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--config", "{missing}"],
     "config file not found"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--harmonics", "0"],
     "--harmonics: must be an integer >= 1 (got '0')"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--harmonics", "2.5"],
     "--harmonics: must be an integer >= 1 (got '2.5')"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--method", "newton"],
     "--method: invalid choice: 'newton'"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--samples", "4"],
     "solver.samples: must be >= 8 (got 4)"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--config", "{generic}", "--set",
      "km=6e8"], "gear parameters do not apply to the generic [system]"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--config", "{generic}", "--preset",
      "table1"], "--preset table1: cannot be combined with the generic [system]"),
    (["solve", "--omega", "1e300", "--out", "{out}", *GEAR],
     "--omega 1e+300: the highest harmonic frequency"),
    (["solve", "--omega", "0.3", "--out", "{out}", "--set", "z1=97", "--set", "z2=89"],
     "solver.harmonics: the default 129495"),
    (["check", "{missing}"], "config file not found"),
    (["check", "{generic}", "--config", "{other}"], "config given twice"),
    (["solve", "--omega", "0.3", "--out", "{blocker}/sub", *GEAR], "cannot create"),
    (["solve", "--omega", "0.3", "--out", "{blocker}", *GEAR],
     "exists and is not a directory"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, generic_config,
                                                            argv, needle):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder")
    other = tmp_path / "other.toml"
    other.write_text("")
    names = {"out": tmp_path / "out", "missing": tmp_path / "missing.toml",
             "generic": generic_config, "blocker": blocker, "other": other}
    argv = [a.format(**names) for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    code, stdout, err = run(argv, capsys)
    assert code == 2, (argv, err)
    assert_one_line_error(err)
    assert needle in err, (argv, err)  # the message names the input and the rule
    assert "usage:" not in err and stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_bad_config_error_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(GENERIC.replace("half_gap = 1.0", "half_gap = -1.0"))
    code, _, err = run(["check", bad], capsys)
    assert code == 2
    assert_one_line_error(err)
    assert f"{bad}: system.backlash[1].half_gap: must be >= 0 (got -1.0)" in err


# -- numerical and internal failures -------------------------------------------------------------


def test_numerical_failure_exits_3_and_keeps_the_manifest(tmp_path, capsys, monkeypatch):
    import geardyn.harmonic.newton as newton

    real = newton.solve_periodic

    def not_converging(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), converged=False, residual=0.25)

    monkeypatch.setattr(newton, "solve_periodic", not_converging)
    out = tmp_path / "o"
    code, _, err = run(["solve", *GEAR, "--omega", "0.3", "--out", out], capsys)
    assert code == 3
    assert_one_line_error(err, "numerical failure")
    assert "omega=0.3" in err and "residual 2.500e-01" in err
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "failed" and manifest["residual"] == 0.25
    assert not (out / "solution.json").exists()


def test_unexpected_error_exits_1_with_a_hint(tmp_path, capsys, monkeypatch):
    import geardyn.cli.check as check

    def boom(args):
        raise RuntimeError("kaput")

    monkeypatch.setattr(check, "run", boom)
    code, _, err = run(["check", *GEAR], capsys)
    assert code == 1
    assert_one_line_error(err, "internal error")
    assert "RuntimeError: kaput" in err and "--debug" in err
    code, _, err = run(["check", *GEAR, "--debug"], capsys)
    assert code == 1 and "Traceback" in err


# -- check, help, version -------------------------------------------------------------------------


def test_check_gear_pair(capsys):
    code, out, err = run(["check", *GEAR], capsys)
    assert code == 0, err
    for needle in ("w0 = sqrt(kt1/J1)/4", "k11", "c12", "a1", "base frequency W = 20 * omega",
                   "mesh harmonic of W = 1", "System: 2 DOF", "OK: valid gear pair"):
        assert needle in out, needle


def test_check_generic(capsys, generic_config):
    code, out, err = run(["check", generic_config], capsys)
    assert code == 0, err
    assert "System: 1 DOF" in out and "omega = W" in out and "OK: valid system" in out


@pytest.mark.parametrize("command", [name.rsplit(".", 1)[-1] for name in cli_main.COMMANDS])
def test_every_subcommand_help_lists_units(capsys, command):
    code, out, _ = run([command, "--help"], capsys)
    assert code == 0
    for needle in ("[N/m]", "[kg m^2]", "dimensionless", "rad/s"):
        assert needle in out, (command, needle)


def test_top_level_help_and_version(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0 and "check" in out and "solve" in out
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and out.startswith("geardyn ")


def test_registry_modules_follow_the_interface():
    modules = cli_main.load_commands()
    names = [m.NAME for m in modules]
    assert names[:2] == ["check", "solve"] and len(set(names)) == len(names)
    assert names == [m.rsplit(".", 1)[-1] for m in cli_main.COMMANDS]


def test_help_does_not_import_heavy_libraries():
    code = ("import sys; from geardyn.cli.main import main; "
            "import contextlib, io\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['--help']) == 0 and main(['solve', '--help']) == 0\n"
            "heavy = [m for m in ('matplotlib', 'xarray', 'numba', 'pydantic', 'dask', 'scipy') "
            "if m in sys.modules]\n"
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


#: what the start-up of ``geardyn`` must not pay for before it needs it
HEAVY = ("numpy", "matplotlib", "xarray", "dask", "distributed", "scipy", "numba", "pydantic",
         "PIL")


def _modules_after(code: str) -> dict:
    """``sys.modules`` facts of a fresh interpreter after ``code`` (stdout discarded)."""
    probe = textwrap.dedent("""\
        import contextlib, io, json, sys
        with contextlib.redirect_stdout(io.StringIO()):
        {code}
        print(json.dumps({{"top": sorted({{m.split(".")[0] for m in sys.modules}}),
                          "all": sorted(sys.modules)}}))
        """).format(code=textwrap.indent(textwrap.dedent(code), "    "))
    out = subprocess.run([sys.executable, "-c", probe], check=True, timeout=120,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_import_and_frc_help_do_not_import_heavy_libraries():
    mods = _modules_after("import geardyn.cli.main\nimport geardyn.plots\n")
    assert not set(HEAVY) & set(mods["top"]), set(HEAVY) & set(mods["top"])
    mods = _modules_after("from geardyn.cli.main import main\n"
                          "assert main(['frc', '--help']) == 0\n")
    assert not set(HEAVY) & set(mods["top"]), set(HEAVY) & set(mods["top"])


def test_a_named_command_imports_only_its_own_module():
    mods = _modules_after("from geardyn.cli.main import main\n"
                          "assert main(['check', '--preset', 'table1']) == 0\n")
    loaded = {m for m in mods["all"] if m.startswith("geardyn.cli.")}
    assert loaded == {"geardyn.cli.common", "geardyn.cli.main", "geardyn.cli.check"}, loaded
    for heavy in ("matplotlib", "xarray", "dask", "numba", "scipy"):
        assert heavy not in mods["top"], heavy


def test_frc_run_imports_no_xarray_dask_or_pyplot(tmp_path):
    out = tmp_path / "frc"
    mods = _modules_after(f"""\
        from geardyn.cli.main import main
        assert main(['frc', '--preset', 'paper', '--from', '0.3', '--to', '0.31',
                     '--out', {str(out)!r}]) == 0
        """)
    assert (out / "frc.png").stat().st_size > 0 and (out / "frc.nc").stat().st_size > 0
    for heavy in ("xarray", "dask", "distributed"):
        assert heavy not in mods["top"], heavy
    for heavy in ("matplotlib.pyplot", "scipy.io", "scipy.sparse", "scipy.optimize"):
        assert heavy not in mods["all"], heavy


def test_lean_matplotlib_import_draws_the_same_png(tmp_path):
    """The console script imports matplotlib without its docstring property tables
    (``geardyn.plots.LEAN_IMPORT``): the figures are byte-identical."""
    code = textwrap.dedent("""\
        import sys
        import geardyn.plots as plots
        from geardyn.plots.frc import frc_figure
        plots.LEAN_IMPORT = sys.argv[1] == "lean"
        fig = frc_figure(
            [{"omega": [0.1, 0.2, 0.3, 0.4], "amplitude": [1.0, 2.0, 1.5, 0.5],
              "stable": [True, True, False, True],
              "impact": ["no_impact", "single_sided", "single_sided", "no_impact"]}],
            special=[{"kind": "fold", "omega": 0.25, "amplitude": 1.8}], title="t")
        plots.save(fig, sys.argv[2])
        import matplotlib.lines
        print(matplotlib.lines.Line2D.set.__doc__.count("antialiased"))
        """)
    docs = {}
    for mode in ("lean", "full"):
        docs[mode] = subprocess.run([sys.executable, "-c", code, mode, str(tmp_path / mode)],
                                    check=True, timeout=120, capture_output=True,
                                    text=True).stdout.split()
    assert (tmp_path / "lean").read_bytes() == (tmp_path / "full").read_bytes()
    assert docs["lean"] == ["0"] and int(docs["full"][0]) > 0  # it did skip the tables


def test_console_script_entry_exits_with_status(monkeypatch):
    import geardyn.plots

    # entry() switches this process to the lean matplotlib import; undone after the test
    monkeypatch.setattr(geardyn.plots, "LEAN_IMPORT", geardyn.plots.LEAN_IMPORT)
    monkeypatch.setattr(sys, "argv", ["geardyn", "--version"])
    with pytest.raises(SystemExit) as info:
        cli_main.entry()
    assert info.value.code == 0
