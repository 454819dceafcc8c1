"""A small netCDF3 writer, so that writing a dataset does not import xarray.

``import xarray`` costs a command about 0.2 s, and xarray then loads dask and distributed
through its chunk-manager discovery (another 0.35 s here). The files written here are the
netCDF3 classic (CDF-1) files ``xarray.Dataset.to_netcdf(engine="scipy")`` writes for the
same dataset, and read back with xarray as identical datasets (tested): float64 variables
with ``_FillValue = NaN``, integers as int32, text as ``char`` with a ``string<N>``
dimension and ``_Encoding = utf-8``, attributes as text, int32 or float64.
"""

from __future__ import annotations

from typing import Any


def table_dataset(cols: dict[str, list], attrs: dict) -> NetCDF3:
    """A CSV table as a netCDF dataset: one variable per column along ``point`` (text columns
    stay text, ``None`` is NaN or ""), with the global attributes ``attrs`` (see
    :func:`geardyn.io.store.nc_attrs`). Used for ``frc.nc`` and the paper's tables.

    Written by :class:`NetCDF3` (the netCDF3 classic file xarray's scipy engine writes for
    the same dataset, without importing xarray, dask and scipy.io: about 1 s of the
    command's start-up)."""
    import numpy as np

    n = len(next(iter(cols.values()))) if cols else 0
    data = {}
    for k, v in cols.items():
        if all(isinstance(a, str) or a is None for a in v) and any(isinstance(a, str) for a in v):
            data[k] = np.array(["" if a is None else a for a in v], dtype=str)
        else:
            data[k] = np.array([np.nan if a is None else float(a) for a in v])
    return dataset({k: ("point", v) for k, v in data.items()},
                   {"point": ("point", np.arange(n, dtype=np.int32))}, attrs)


def dataset(data_vars: dict, coords: dict | None = None, attrs: dict | None = None
            ) -> NetCDF3:
    """A dataset given as ``xarray.Dataset(data_vars, coords, attrs)`` takes it: each entry
    ``name: (dims, values)`` or ``(dims, values, attributes)``, ``dims`` a name or a tuple.
    Dimension sizes come from the values (conflicting sizes raise ``ValueError``)."""
    import numpy as np

    sizes: dict[str, int] = {}
    variables = []
    specs = [(name, spec, False) for name, spec in data_vars.items()]
    specs += [(name, spec, True) for name, spec in (coords or {}).items()]
    for name, spec, _ in specs:
        dims, values = spec[0], np.asarray(spec[1])
        var_attrs = dict(spec[2]) if len(spec) > 2 else {}
        dims = (dims,) if isinstance(dims, str) else tuple(dims)
        if values.ndim != len(dims):
            raise ValueError(f"{name}: {values.ndim}-D values for dimensions {dims}")
        for d, n in zip(dims, values.shape, strict=True):
            if sizes.setdefault(d, n) != n:
                raise ValueError(f"{name}: dimension {d} has size {n}, elsewhere {sizes[d]}")
        variables.append((name, dims, values, var_attrs))
    # CF "coordinates" attributes, as xarray writes them: each data variable names the
    # non-dimension coordinates that fit its dimensions; the others go to the global one
    is_coord = {name: c for name, _, c in specs}
    dims_of = {name: set(dims) for name, dims, _, _ in variables}
    extra = sorted(name for name, dims, _, _ in variables
                   if is_coord[name] and dims != (name,))
    used: set[str] = set()
    for name, dims, _, var_attrs in variables:
        if is_coord[name]:
            continue
        fits = [c for c in extra if dims_of[c] <= set(dims)]
        if fits:
            var_attrs["coordinates"] = " ".join(fits)
            used.update(fits)
    attrs = dict(attrs or {})
    if set(extra) - used:
        attrs["coordinates"] = " ".join(c for c in extra if c not in used)
    out = NetCDF3(sizes, variables, attrs)
    out.coords = {name for name, _, c in specs if c}
    return out


class NetCDF3:
    """A netCDF3 classic (CDF-1) file: dimensions ``sizes`` (name -> length), ``variables``
    ``(name, dims, values, attributes)`` (float, integer or text values) and global
    attributes (str, int, float); see the module text for the conventions."""

    def __init__(self, sizes: dict, variables: list, attrs: dict | None = None) -> None:
        self.sizes, self.variables, self.attrs = dict(sizes), list(variables), attrs or {}
        #: names of the coordinate variables (set by :func:`dataset`)
        self.coords: set[str] = set()

    def to_xarray(self) -> Any:
        """The same dataset as an :class:`xarray.Dataset` (what reading the file back with
        xarray gives, without the file): the library results' ``to_dataset()``."""
        import numpy as np
        import xarray as xr

        data, coords = {}, {}
        for name, dims, values, attrs in self.variables:
            attrs = {k: v for k, v in attrs.items() if k != "coordinates"}
            entry = (dims, np.asarray(values), attrs)
            (coords if name in self.coords else data)[name] = entry
        attrs = {k: v for k, v in self.attrs.items() if k != "coordinates"}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_netcdf(self, path=None, engine: str = "scipy") -> bytes:  # noqa: ARG002
        import struct

        import numpy as np

        def pad(b: bytes) -> bytes:
            return b + b"\0" * (-len(b) % 4)

        def name(t: str) -> bytes:
            b = t.encode()
            return struct.pack(">i", len(b)) + pad(b)

        def attr_list(attrs: dict) -> bytes:
            if not attrs:
                return b"\0" * 8
            out = struct.pack(">ii", 0x0C, len(attrs))
            for k, v in attrs.items():
                if isinstance(v, str):
                    b = v.encode()
                    out += name(k) + struct.pack(">ii", 2, len(b)) + pad(b)
                elif isinstance(v, bool | int | np.integer):
                    out += name(k) + struct.pack(">iii", 4, 1, int(v))
                elif np.ndim(v) == 1 and np.asarray(v).dtype.kind in "iub":  # CF flag_values
                    a = np.asarray(v, dtype=">i4")
                    out += name(k) + struct.pack(">ii", 4, a.size) + a.tobytes()
                elif np.ndim(v) == 1:
                    a = np.asarray(v, dtype=">f8")
                    out += name(k) + struct.pack(">ii", 6, a.size) + a.tobytes()
                else:
                    out += name(k) + struct.pack(">iid", 6, 1, float(v))
            return out

        dims = dict(self.sizes)
        variables = []  # (name, dim names, type, attrs, payload)
        for k, vd, v, va in self.variables:
            v = np.asarray(v)
            if v.dtype.kind in "US":
                flat = [a.encode() if isinstance(a, str) else bytes(a)
                        for a in v.ravel().tolist()]
                width = max([1, *map(len, flat)])
                dim = f"string{width}"
                dims.setdefault(dim, width)
                payload = b"".join(e.ljust(width, b"\0") for e in flat)
                variables.append((k, (*vd, dim), 2, {**va, "_Encoding": "utf-8"}, payload))
            elif v.dtype.kind in "iub":
                if v.size and (v.min() < -(2**31) or v.max() >= 2**31):
                    raise ValueError(f"{k}: integers beyond int32 do not fit netCDF3")
                variables.append((k, vd, 4, va, np.asarray(v, dtype=">i4").tobytes()))
            else:
                variables.append((k, vd, 6, {**va, "_FillValue": float("nan")},
                                  np.asarray(v, dtype=">f8").tobytes()))
        dim_ids = {d: i for i, d in enumerate(dims)}
        head = b"CDF\x01" + struct.pack(">i", 0)
        head += struct.pack(">ii", 0x0A, len(dims)) + b"".join(
            name(d) + struct.pack(">i", size) for d, size in dims.items())
        head += attr_list(self.attrs)

        def var_list(offsets: list[int]) -> bytes:
            out = struct.pack(">ii", 0x0B, len(variables))
            for (k, vd, typ, va, payload), begin in zip(variables, offsets, strict=True):
                out += name(k) + struct.pack(">i", len(vd))
                out += b"".join(struct.pack(">i", dim_ids[d]) for d in vd)
                out += attr_list(va) + struct.pack(">iii", typ, len(pad(payload)), begin)
            return out

        start = len(head) + len(var_list([0] * len(variables)))
        offsets, pos = [], start
        for v in variables:
            offsets.append(pos)
            pos += len(pad(v[4]))
        return head + var_list(offsets) + b"".join(pad(v[4]) for v in variables)
