"""Result storage: atomic writers and the output-folder guard.

Every file is written atomically (temporary file in the same directory, ``fsync``,
``os.replace``), so an interrupted run leaves either the previous file or the new one, never
a truncated one. :class:`OutputFolder` guards an output directory with a ``run.json``
manifest: a folder holding a *different* run (other command or parameters) is not
overwritten without ``force``; the *same* run resumes in place. The folder is checked to be
creatable and writable before any result is computed.

Heavy libraries (matplotlib, xarray) are imported only by the writers that need them.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import math
import os
import shlex
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import IO, Any

from geardyn.errors import ConfigError

MANIFEST = "run.json"
STATUS_RUNNING = "running"
STATUS_COMPLETE = "complete"
STATUS_FAILED = "failed"
STATUS_INTERRUPTED = "interrupted"


class OutputError(ConfigError):
    """The output folder cannot be used (unwritable, or holds another run): exit status 2."""


# -- JSON-ready values -------------------------------------------------------------------------


def to_jsonable(obj: Any) -> Any:
    """``obj`` with numpy values, dataclasses, paths and tuples made JSON-ready.

    Non-finite floats become ``None`` (JSON has no NaN); mapping keys become strings.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(asdict(obj))
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "tolist"):  # numpy arrays and scalars, without importing numpy here
        return to_jsonable(obj.tolist())
    if isinstance(obj, Iterable):
        return [to_jsonable(v) for v in obj]
    return str(obj)


def dumps_json(obj: Any) -> str:
    """Indented JSON text of :func:`to_jsonable` ``(obj)`` (strict: no NaN)."""
    return json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"


def fingerprint(obj: Any) -> str:
    """Stable SHA-256 of the canonical JSON of ``obj`` (identifies a run)."""
    text = json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


# -- atomic writers ----------------------------------------------------------------------------


def _umask() -> int:
    # mkstemp creates 0600 files; results should get the usual permissions
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a temporary file in the same directory,
    which is flushed, fsynced and moved over ``path`` with :func:`os.replace`.

    ``OSError`` (disk full, permissions) is raised as :class:`OutputError`; the temporary file
    is removed on any failure.
    """
    path = Path(path)
    directory = path.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
        raise
    _fsync_dir(directory)
    return path


def _fsync_dir(directory: Path) -> None:
    # make the rename itself durable; not every platform/filesystem supports it
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write(path, lambda fh: fh.write(data))


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    """JSON file of ``obj`` (see :func:`to_jsonable`)."""
    return write_text(path, dumps_json(obj))


def csv_text(columns: Mapping[str, Sequence[float]]) -> str:
    """CSV with a header row; numbers in ``repr`` precision (they read back exactly)."""
    names = list(columns)
    for name in names:
        if any(c in name for c in ',"\n\r'):
            raise ValueError(f"CSV column name {name!r} needs quoting")
    data = [_as_list(columns[n]) for n in names]
    lengths = {len(d) for d in data}
    if len(lengths) > 1:
        raise ValueError(f"CSV columns differ in length: {[len(d) for d in data]}")
    rows = (",".join(map(_cell, row)) for row in zip(*data, strict=True))
    return ",".join(names) + "\n" + "".join(r + "\n" for r in rows)


def _as_list(values: Any) -> list[Any]:
    return values.tolist() if hasattr(values, "tolist") else list(values)


def _cell(value: Any) -> str:
    if value is None:  # not applicable (e.g. omega_mesh of a generic system): empty cell
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return str(int(value))
    return str(value)


def write_csv(path: str | Path, columns: Mapping[str, Sequence[float]]) -> Path:
    """CSV file of equally long ``columns`` (see :func:`csv_text`)."""
    return write_text(path, csv_text(columns))


def read_csv(path: str | Path) -> dict[str, list[str]]:
    """The columns of a CSV file written by :func:`write_csv`, as text cells (header order).

    ``float(cell)`` gives back the written float exactly (``repr`` precision); an empty cell
    was ``None``. Raises ``ValueError`` for a file without a header or with ragged rows.
    """
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty CSV file")
    header, body = rows[0], rows[1:]
    if any(len(r) != len(header) for r in body):
        raise ValueError(f"{path}: rows differ in length from the header")
    return {name: [r[i] for r in body] for i, name in enumerate(header)}


def write_figure(path: str | Path, figure: Any, *, dpi: int = 120) -> Path:
    """Save a matplotlib ``figure`` as PNG, atomically."""
    return atomic_write(path, lambda fh: figure.savefig(fh, format="png", dpi=dpi))


def write_netcdf(path: str | Path, dataset: Any) -> Path:
    """Save an xarray ``dataset`` as netCDF (scipy engine: netCDF3, no C library needed)."""
    data = dataset.to_netcdf(path=None, engine="scipy")
    return write_bytes(path, bytes(data))


def read_netcdf(path: str | Path) -> Any:
    """Load a dataset written by :func:`write_netcdf` fully into memory (file closed)."""
    import xarray as xr

    with xr.open_dataset(path, engine="scipy") as ds:
        return ds.load()


def nc_attrs(attrs: Mapping[str, Any]) -> dict[str, str | int | float]:
    """Attributes netCDF3 can hold: str/int/float; dicts, lists and ``None`` as JSON strings.

    Strings are made ASCII (backslash escapes) because netCDF3 attribute text is bytes.
    """
    out: dict[str, str | int | float] = {}
    for key, value in attrs.items():
        if isinstance(value, bool):
            out[key] = int(value)
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[key] = value
        elif isinstance(value, str):
            out[key] = value.encode("ascii", "backslashreplace").decode("ascii")
        else:
            out[key] = json.dumps(to_jsonable(value), sort_keys=True)
    return out


# -- the output folder ---------------------------------------------------------------------------


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def command_line(argv: Sequence[str]) -> str:
    """The shell-quoted ``geardyn ...`` command line."""
    return shlex.join(["geardyn", *argv])


class OutputFolder:
    """An output directory guarded by a ``run.json`` manifest.

    ``identity`` (the command and the resolved parameters/options that determine the
    results) is fingerprinted: an existing folder whose manifest has another fingerprint is
    refused unless ``force`` (then the files it listed are removed first); the same
    fingerprint resumes (``resumed`` is true and ``previous`` holds the old manifest). A
    non-empty directory without a manifest is refused unless ``force``. ``arguments`` is the
    whole argv after ``geardyn`` (command included), recorded for provenance only.

    Use :meth:`prepare` before computing anything (it creates the folder, checks that it is
    writable and writes the manifest with status ``running``), the ``write_*`` methods for
    the results (recorded in the manifest's ``outputs``) and :meth:`complete` /
    :meth:`fail` at the end.
    """

    def __init__(self, path: str | Path, *, command: str, arguments: Sequence[str] = (),
                 parameters: Mapping[str, Any] | None = None, force: bool = False) -> None:
        self.path = Path(path)
        self.command = command
        self.arguments = list(arguments)
        self.parameters = to_jsonable(dict(parameters or {}))
        self.force = force
        self.fingerprint = fingerprint({"command": command, "parameters": self.parameters})
        self.resumed = False
        self.previous: dict[str, Any] | None = None
        self.outputs: list[str] = []
        self.manifest: dict[str, Any] = {}

    # -- set up ------------------------------------------------------------------------------
    def prepare(self) -> OutputFolder:
        """Create/check the folder and write ``run.json`` (status ``running``)."""
        label = f"--out {_printable(str(self.path))}"
        created = self._make_dirs(label)
        try:
            self._probe(label)
            self._check_previous(label)
            self.manifest = {
                "geardyn_version": _version(),
                "command": self.command,
                "arguments": self.arguments,
                "command_line": command_line(self.arguments),
                "parameters": self.parameters,
                "fingerprint": self.fingerprint,
                "status": STATUS_RUNNING,
                "started": _now(),
                "updated": _now(),
                "resumed": self.resumed,
                "outputs": list(self.outputs),
            }
            self._write_manifest()
        except BaseException:
            for d in reversed(created):  # leave nothing behind when the folder is unusable
                with contextlib.suppress(OSError):
                    d.rmdir()
            raise
        return self

    def _make_dirs(self, label: str) -> list[Path]:
        """Create the folder and missing parents; return those created (for clean-up)."""
        if "\x00" in str(self.path):
            raise OutputError(f"{label}: not a valid folder name")
        if self.path.exists() and not self.path.is_dir():
            raise OutputError(f"{label}: exists and is not a directory")
        missing = [p for p in (self.path, *self.path.parents) if not p.exists()]
        created: list[Path] = []
        for p in reversed(missing):
            try:
                p.mkdir()
            except FileExistsError:
                if not p.is_dir():
                    self._rollback(created)
                    raise OutputError(f"{label}: {p} exists and is not a directory") from None
            except OSError as exc:
                self._rollback(created)
                raise OutputError(f"{label}: cannot create {p} ({exc.strerror or exc})") from None
            else:
                created.append(p)
        return created

    @staticmethod
    def _rollback(created: list[Path]) -> None:
        for d in reversed(created):
            with contextlib.suppress(OSError):
                d.rmdir()

    def _probe(self, label: str) -> None:
        # os.access() is not reliable (root, ACLs, read-only mounts): really write a file
        try:
            fd, tmp = tempfile.mkstemp(prefix=".geardyn-probe.", dir=self.path)
            try:
                os.write(fd, b"ok")
                os.fsync(fd)
            finally:
                os.close(fd)
                os.unlink(tmp)
        except OSError as exc:
            raise OutputError(f"{label}: folder is not writable ({exc.strerror or exc})"
                              ) from None

    def _check_previous(self, label: str) -> None:
        manifest = self.path / MANIFEST
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text(encoding="utf-8"))
                if not isinstance(old, dict):
                    raise ValueError("not a JSON object")
            except (OSError, ValueError) as exc:
                if not self.force:
                    raise OutputError(f"{label}: unreadable {MANIFEST} ({exc}); use --force to "
                                      f"overwrite") from None
                return
            if old.get("fingerprint") == self.fingerprint:
                self.resumed = True
                self.previous = old
                self.outputs = [str(o) for o in old.get("outputs", []) if isinstance(o, str)]
                return
            if not self.force:
                what = old.get("command_line") or old.get("command") or "another run"
                raise OutputError(f"{label}: holds a different run ({what}; status "
                                  f"{old.get('status', '?')}); use --force to overwrite or "
                                  f"choose another folder")
            self.previous = old
            self._remove_outputs(old.get("outputs", []))
        elif not self.force and any(p.name != MANIFEST for p in self.path.iterdir()):
            raise OutputError(f"{label}: exists, is not empty and has no {MANIFEST} (not a "
                              f"geardyn output folder); use --force or choose another folder")

    def _remove_outputs(self, names: Iterable[Any]) -> None:
        """Remove the files a replaced run listed (only plain names inside this folder)."""
        for name in names:
            if not isinstance(name, str) or Path(name).name != name or name == MANIFEST:
                continue
            with contextlib.suppress(OSError):
                (self.path / name).unlink()

    # -- writing -----------------------------------------------------------------------------
    def file(self, name: str) -> Path:
        """Path of the output ``name`` (a plain file name inside the folder)."""
        if Path(name).name != name:
            raise ValueError(f"output name {name!r} must be a plain file name")
        return self.path / name

    def _record(self, name: str) -> Path:
        if name not in self.outputs:
            self.outputs.append(name)
        return self.file(name)

    def reserve(self, name: str) -> Path:
        """Record ``name`` as an output and return its path, for a file another process
        writes (a figure worker, :mod:`geardyn.plots.worker`)."""
        return self._record(name)

    def write_json(self, name: str, obj: Any) -> Path:
        return write_json(self._record(name), obj)

    def write_text(self, name: str, text: str) -> Path:
        return write_text(self._record(name), text)

    def write_csv(self, name: str, columns: Mapping[str, Sequence[float]]) -> Path:
        return write_csv(self._record(name), columns)

    def write_figure(self, name: str, figure: Any, **kwargs: Any) -> Path:
        return write_figure(self._record(name), figure, **kwargs)

    def write_netcdf(self, name: str, dataset: Any) -> Path:
        return write_netcdf(self._record(name), dataset)

    # -- status --------------------------------------------------------------------------------
    def update(self, **fields: Any) -> None:
        """Merge ``fields`` into the manifest and rewrite it."""
        self.manifest.update(to_jsonable(fields))
        self._write_manifest()

    def complete(self, **fields: Any) -> None:
        self.update(status=STATUS_COMPLETE, finished=_now(), **fields)

    def fail(self, error: str, **fields: Any) -> None:
        self.update(status=STATUS_FAILED, error=error, finished=_now(), **fields)

    @contextlib.contextmanager
    def guard(self) -> Iterator[OutputFolder]:
        """Mark the run ``failed`` in the manifest (with the error) if the block raises
        (``interrupted`` on Ctrl-C or SIGTERM).

        Files already written stay: whatever finished is kept. The exception propagates.
        """
        try:
            yield self
        except BaseException as exc:
            details = {k: getattr(exc, k) for k in ("residual", "iterations", "where")
                       if hasattr(exc, k)}
            with contextlib.suppress(Exception):  # never mask the original error
                if isinstance(exc, KeyboardInterrupt):  # Ctrl-C / SIGTERM: resumable
                    self.update(status=STATUS_INTERRUPTED, error=str(exc) or "interrupted",
                                finished=_now())
                else:
                    self.fail(f"{type(exc).__name__}: {exc}", **details)
            raise

    def _write_manifest(self) -> None:
        self.manifest["outputs"] = list(self.outputs)
        self.manifest["updated"] = _now()
        write_json(self.path / MANIFEST, self.manifest)


def as_output(target: Any, command: str, parameters: Mapping[str, Any] | None = None
              ) -> OutputFolder:
    """``target`` if it is an :class:`OutputFolder`, else a prepared folder at that path for
    a library result's ``write`` (a folder holding another run is replaced, as with
    ``--force``; the manifest records the command and the parameters)."""
    if isinstance(target, OutputFolder):
        return target
    out = OutputFolder(target, command=command, parameters=parameters, force=True).prepare()
    out.complete()
    return out


def float_columns(columns: Mapping[str, list[str]], names: Any = None) -> dict[str, Any]:
    """Text columns of :func:`geardyn.io.store.read_csv` as float arrays (exact)."""
    import numpy as np

    return {k: np.array([float(c) for c in columns[k]], dtype=float)
            for k in (columns if names is None else names)}


def saved_attr(path: Any, name: str) -> Any:
    """Attribute ``name`` of a saved netCDF dataset, JSON-decoded (figure settings etc.)."""
    import json

    import xarray as xr

    with xr.open_dataset(path, engine="scipy") as ds:
        value = ds.attrs[name]
    return json.loads(value) if isinstance(value, str) else value


def _printable(text: str) -> str:
    return text if text.isprintable() else repr(text)


def _version() -> str:
    from geardyn import __version__

    return __version__
