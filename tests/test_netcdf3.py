"""geardyn's netCDF3 writer against xarray's: the datasets of solve, simulate and compare,
written both ways, read back identical."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from geardyn.io import netcdf3
from geardyn.io.store import read_netcdf


def _xarray_dataset(data_vars, coords=None, attrs=None):
    ds = xr.Dataset(data_vars, coords=coords, attrs=attrs)

    class _Wrap:
        def to_netcdf(self, path=None, engine="scipy"):
            return bytes(ds.to_netcdf(path=None, engine=engine))

    return _Wrap()


def test_a_dataset_of_every_kind_reads_back_as_xarray_writes_it(tmp_path):
    def build(make):
        return make(
            {"x": (("dof", "tau"), np.arange(6.0).reshape(2, 3), {"units": "m", "n": 3}),
             "h": ("it", np.array([1e-3, np.nan])),
             "names": ("dof", np.array(["a", "\u00e9t\u00e9"])),
             "flag": ("it", np.array([1, 0], dtype=np.int64))},
            {"tau": ("tau", np.linspace(0, 1, 3), {"long_name": "t"}),
             "dof": ("dof", np.array(["x1", "x2"])),
             "it": ("it", np.arange(2)),
             "tau_s": ("tau", np.array([0.0, 0.5, 2.0]), {"units": "s"}),  # on x
             "alone": ("zz", np.ones(2))},  # on no variable: the global attribute
            {"title": "t\u00e9st", "k": 2, "v": 0.5})

    (tmp_path / "ours.nc").write_bytes(build(netcdf3.dataset).to_netcdf())
    (tmp_path / "ref.nc").write_bytes(build(_xarray_dataset).to_netcdf())
    xr.testing.assert_identical(read_netcdf(tmp_path / "ours.nc"),
                                read_netcdf(tmp_path / "ref.nc"))


def test_sizes_and_ranges_are_checked():
    with pytest.raises(ValueError, match="dimension tau has size 4, elsewhere 3"):
        netcdf3.dataset({"a": ("tau", np.zeros(3)), "b": ("tau", np.zeros(4))})
    with pytest.raises(ValueError, match="1-D values for dimensions"):
        netcdf3.dataset({"a": (("x", "y"), np.zeros(3))})
    with pytest.raises(ValueError, match="beyond int32"):
        netcdf3.dataset({"a": ("x", np.array([2**40]))}).to_netcdf()


@pytest.mark.parametrize("command", ["solve", "simulate", "compare"])
def test_command_datasets_read_back_as_xarray_writes_them(tmp_path, monkeypatch, command):
    """The dataset a command writes, given to both writers (the same arguments)."""
    from geardyn.cli.main import main

    args = {"solve": ["solve", "--preset", "paper", "--omega", "0.25"],
            "simulate": ["simulate", "--preset", "paper", "--omega", "0.25", "--periods", "5"],
            "compare": ["compare", "--preset", "paper", "--omega", "0.25"]}[command]
    calls = []
    ours_dataset = netcdf3.dataset

    def recording(*a, **k):
        calls.append((a, k))
        return ours_dataset(*a, **k)

    monkeypatch.setattr(netcdf3, "dataset", recording)
    assert main([*args, "--out", str(tmp_path / "run")]) == 0
    assert calls
    for i, (a, k) in enumerate(calls):
        (tmp_path / f"ours{i}.nc").write_bytes(ours_dataset(*a, **k).to_netcdf())
        (tmp_path / f"ref{i}.nc").write_bytes(_xarray_dataset(*a, **k).to_netcdf())
        ours, ref = read_netcdf(tmp_path / f"ours{i}.nc"), read_netcdf(tmp_path / f"ref{i}.nc")
        assert ours.sizes and set(ours.variables) == set(ref.variables)
        xr.testing.assert_identical(ours, ref)
