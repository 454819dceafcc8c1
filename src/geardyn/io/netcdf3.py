"""A small netCDF3 writer for tables, so that writing a dataset does not import xarray."""

from __future__ import annotations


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
    return NetCDF3(n, data, attrs)


class NetCDF3:
    """A netCDF3 classic (CDF-1) file of 1-D variables along ``point`` (float64, or text as
    ``char`` with a ``string<N>`` dimension and ``_Encoding = utf-8``), an int32 ``point``
    coordinate and global attributes (str, int, float): the layout and conventions of
    ``xarray.Dataset.to_netcdf(engine="scipy")``, which reads it back as the same dataset."""

    def __init__(self, n: int, data: dict, attrs: dict) -> None:
        self.n, self.data, self.attrs = n, data, attrs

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
                else:
                    out += name(k) + struct.pack(">iid", 6, 1, float(v))
            return out

        dims = {"point": self.n}
        variables = []  # (name, dim names, type, attrs, payload)
        for k, v in self.data.items():
            if v.dtype.kind == "U":
                enc = [a.encode() for a in v.tolist()]
                width = max([1, *map(len, enc)])
                dim = f"string{width}"
                dims.setdefault(dim, width)
                payload = b"".join(e.ljust(width, b"\0") for e in enc)
                variables.append((k, ("point", dim), 2, {"_Encoding": "utf-8"}, payload))
            else:
                variables.append((k, ("point",), 6, {"_FillValue": float("nan")},
                                  np.asarray(v, dtype=">f8").tobytes()))
        variables.append(("point", ("point",), 4, {},
                          np.arange(self.n, dtype=">i4").tobytes()))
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
