"""Ahead-of-time compiled kernels: the numba kernels built into extension modules at install.

A JIT-compiled kernel costs its compilation on the first run on a machine (2 to 30 s a
command) and numba's start-up in every process that loads it (its import and one-time
set-up: about 0.6 s). ``pip install`` therefore also compiles the kernel modules of
:data:`UNITS` ahead of time with numba's ``pycc`` (``setup.py``, :mod:`geardyn._aot_build`),
for the signatures the library calls them with (:mod:`geardyn._aot_signatures`), into
extension modules that need neither numba nor a compilation at run time. The code compiled is
the kernel modules' own: nothing here is a second implementation.

:func:`kernels` gives a unit's compiled functions when its extension exists and was built from
the kernel sources and signature table as they are now (:func:`build_stamp`); otherwise
``None``, and
the caller imports the JIT module as before (a build without a C compiler, a numba without
``pycc``, an edited kernel source). A pycc function trusts its arguments' types (an array of
another dtype, rank or layout would be read as the declared one), so every call is checked
here against the exported signatures first, as numba's dispatcher does; a call that matches
none runs the JIT kernel instead (:data:`FALLBACKS` counts them), never a wrong one.

Set ``GEARDYN_AOT=0`` to ignore the extensions (the JIT kernels then run as before), or
``GEARDYN_AOT=hb,exact,analysis`` (a comma list of units) to use only those. The results are
the same either way (bit for bit in the tests here), and so, nearly, is the speed: compiled
ahead of time, a kernel pays about 1 us per array it returns and the checks of its
arguments. The extensions are built with LLVM's large code model
(:data:`geardyn._aot_build.CODE_MODEL`): with pycc's default (small) one, the Newmark step
loop came out with loop-carried values spilled to the stack and ran 15-20 % slower than the
JIT kernel on the AMD EPYC of RESULTS.md; with the large one it runs as fast.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

#: unit -> (JIT kernel module, extension module, source files (relative to the package) whose
#: code the extension compiles: the kernel module and every geardyn module it imports)
UNITS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "hb": ("geardyn.harmonic._kernels", "geardyn._aot_hb",
           ("harmonic/_kernels.py", "jit.py")),
    "exact": ("geardyn.integrate._exact_kernels", "geardyn._aot_exact",
              ("integrate/_exact_kernels.py", "integrate/_constants.py", "jit.py")),
    "newmark": ("geardyn.integrate._kernels", "geardyn._aot_newmark",
                ("integrate/_kernels.py", "integrate/_kernel_parts.py",
                 "integrate/_constants.py", "jit.py")),
    "analysis": ("geardyn.analysis._kernels", "geardyn._aot_analysis",
                 ("analysis/_kernels.py", "jit.py")),
}
#: kernels that only wrap a LAPACK call: numba's LAPACK is scipy's, whose import (0.3 s) a
#: compiled call would pay at its first use, so a unit's namespace takes them from the module
#: named here (NumPy calling its own LAPACK: the same factorisation from Python); not exported
DELEGATED: dict[str, dict[str, str]] = {
    "hb": {"bordered_solve": "geardyn.harmonic._kernels_np"},
}
ENV = "GEARDYN_AOT"
#: calls that matched no exported signature and ran the JIT kernel: ``(unit, name) -> count``
FALLBACKS: dict[tuple[str, str], int] = {}
_PACKAGE = Path(__file__).resolve().parent
_loaded: dict[str, Any] = {}


def stamp(unit: str) -> int:
    """A 60-bit digest of the unit's source files (what the signature table records)."""
    digest = hashlib.sha256(unit.encode())
    for rel in UNITS[unit][2]:
        digest.update(rel.encode())
        digest.update((_PACKAGE / rel).read_bytes())
    return int(digest.hexdigest()[:15], 16)


def build_stamp(unit: str) -> int:
    """A 60-bit digest of what an extension is built from: the sources, the signatures
    exported (their order numbers the exports) and the delegated names. The extension stores
    it; one that differs from today's is not used."""
    from geardyn import _aot_signatures as table

    text = repr((stamp(unit), table.SIGNATURES.get(unit, {}), DELEGATED.get(unit, {})))
    return int(hashlib.sha256(text.encode()).hexdigest()[:15], 16)


# ---- argument checks (the types numba's typeof gives, from the compact specs of the table) ----
_SCALARS: dict[str, tuple[type, ...]] = {
    "f8": (float, np.float64),
    "i8": (int, np.int64),
    "b1": (bool, np.bool_),
    "c16": (complex, np.complex128),
}
_DTYPES = {"f8": np.dtype(np.float64), "i8": np.dtype(np.int64), "i1": np.dtype(np.int8),
           "b1": np.dtype(np.bool_), "c16": np.dtype(np.complex128),
           "u1": np.dtype(np.uint8)}


def parse_spec(spec: str) -> Any:
    """``"f8"`` (a scalar), ``"f8[2C]"`` (a C-contiguous writable 2-D float64 array; ``A``
    any layout, ``r`` after the layout: read-only) or ``"(spec, spec, ...)"`` (a tuple) into
    the nested form :func:`_matches` checks."""
    spec = spec.strip()
    if spec.startswith("("):
        inner = spec[1:-1].strip()
        items, depth, start = [], 0, 0
        for i, ch in enumerate(inner):
            if ch == "(":
                depth += 1
            elif ch == ")":
                depth -= 1
            elif ch == "," and depth == 0:
                items.append(inner[start:i])
                start = i + 1
        if inner[start:].strip():
            items.append(inner[start:])
        return ("t", tuple(parse_spec(x) for x in items))
    if spec.endswith("]"):
        dt, rest = spec[:-1].split("[")
        ndim = int(rest[:-1] if not rest.endswith("r") else rest[:-2])
        layout = rest[len(str(ndim))]
        return ("a", _DTYPES[dt], ndim, layout == "C", not rest.endswith("r"))
    return ("s", _SCALARS[spec], spec == "i8")


def _same_dtype(t: np.dtype, want: np.dtype) -> bool:
    """Identity first (an array NumPy made has the builtin dtype object); an array a
    compiled kernel returned has an equal dtype object of its own, so the number and the
    byte order decide then (a dtype's ``==`` costs a microsecond)."""
    return t is want or (t.num == want.num and t.isnative)


def _matches(value: Any, spec: Any) -> bool:
    """Whether ``value`` has the numba type of ``spec`` (for an array: dtype, rank, C layout
    where the spec asks for it, writability)."""
    kind = spec[0]
    if kind == "a":
        return (type(value) is np.ndarray and _same_dtype(value.dtype, spec[1])
                and value.ndim == spec[2]
                and (not spec[3] or value.flags.c_contiguous)
                and value.flags.writeable == spec[4])
    if kind == "s":
        # bool is an int subclass but numba types it boolean
        return type(value) in spec[1] and not (spec[2] and type(value) is bool)
    if type(value) is not tuple or len(value) != len(spec[1]):
        return False
    return all(_matches(v, s) for v, s in zip(value, spec[1], strict=True))


def _checker(specs: tuple) -> Any:
    """A function ``check(args) -> bool``: :func:`_matches` of every argument, written out as
    straight-line code (it runs before every call: a loop over the specs cost more than the
    kernel's own call overhead). A tuple argument that passed is remembered by identity: the
    tables a run passes to every call are the same objects."""
    env: dict[str, Any] = {"nd": np.ndarray, "matches": _matches, "seen": [None] * len(specs),
                           "specs": specs}
    lines = ["def check(args):", f"    if len(args) != {len(specs)}:", "        return False"]
    for i, spec in enumerate(specs):
        a = f"a{i}"
        lines.append(f"    {a} = args[{i}]")
        if spec[0] == "a":
            # _same_dtype, written out (a call per argument costs as much as the check)
            env[f"D{i}"] = spec[1]
            lines += [f"    if type({a}) is not nd or {a}.ndim != {spec[2]}:",
                      "        return False",
                      f"    t = {a}.dtype",
                      f"    if t is not D{i} and (t.num != {spec[1].num} or not t.isnative):",
                      "        return False",
                      f"    f = {a}.flags",
                      f"    if {'not f.c_contiguous or ' if spec[3] else ''}"
                      f"{'not ' if spec[4] else ''}f.writeable:",
                      "        return False"]
        elif spec[0] == "s":
            env[f"S{i}"] = spec[1]
            no_bool = f" or type({a}) is bool" if spec[2] else ""
            lines += [f"    if type({a}) not in S{i}{no_bool}:", "        return False"]
        else:
            lines += [f"    if {a} is not seen[{i}]:",
                      f"        if not matches({a}, specs[{i}]):",
                      "            return False",
                      f"        seen[{i}] = {a}"]
    lines.append("    return True")
    exec("\n".join(lines), env)
    return env["check"]


class _Kernel:
    """One exported kernel: its compiled variants, each behind the check of its signature."""

    __slots__ = ("unit", "name", "variants")

    def __init__(self, unit: str, name: str, variants: list[tuple[tuple, Any]]) -> None:
        self.unit, self.name = unit, name
        self.variants = [(_checker(specs), fn) for specs, fn in variants]

    def __call__(self, *args: Any) -> Any:
        for check, fn in self.variants:
            if check(args):
                return fn(*args)
        key = (self.unit, self.name)
        FALLBACKS[key] = FALLBACKS.get(key, 0) + 1
        jit_module = importlib.import_module(UNITS[self.unit][0])
        return getattr(jit_module, self.name)(*args)


def enabled(unit: str) -> bool:
    """Whether ``GEARDYN_AOT`` lets the unit use its extension (unset or ``1``: every unit;
    ``0``: none; a comma list: those units)."""
    value = os.environ.get(ENV, "").strip().lower()
    if value in ("", "1"):
        return True
    if value == "0":
        return False
    names = {v.strip() for v in value.split(",") if v.strip()}
    unknown = names - set(UNITS)
    if unknown:
        from geardyn.errors import ConfigError

        raise ConfigError(f"{ENV}: must be 0, 1 or a comma list of {', '.join(UNITS)} "
                          f"(got {sorted(unknown)[0]!r})")
    return unit in names


def check_environment() -> None:
    """Raise :class:`geardyn.errors.ConfigError` for a malformed ``GEARDYN_AOT`` (a command
    checks it before it writes anything)."""
    enabled(next(iter(UNITS)))


def _load(unit: str) -> Any:
    if not enabled(unit):
        return None
    from geardyn import _aot_signatures as table

    jit_name, ext_name, _ = UNITS[unit]
    try:
        ext = importlib.import_module(ext_name)
    except ImportError:
        return None
    if ext._stamp() != build_stamp(unit):
        return None  # built from other sources or another table: the JIT kernels are current
    namespace = ModuleType(jit_name + "_aot")
    namespace.__doc__ = f"Ahead-of-time compiled {jit_name} (see geardyn.aot)."

    def missing(name: str) -> Any:  # a name the table does not export: the JIT module's
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(importlib.import_module(jit_name), name)

    namespace.__getattr__ = missing  # type: ignore[method-assign]
    for name, module in DELEGATED.get(unit, {}).items():
        setattr(namespace, name, getattr(importlib.import_module(module), name))
    for name, signatures in table.SIGNATURES.get(unit, {}).items():
        if name in DELEGATED.get(unit, {}):
            continue
        variants = []
        for k, specs in enumerate(signatures):
            fn = getattr(ext, f"{name}__{k}", None)
            if fn is not None:
                variants.append((tuple(parse_spec(s) for s in specs), fn))
        if variants:
            setattr(namespace, name, _Kernel(unit, name, variants))
    return namespace


def kernels(unit: str) -> ModuleType | None:
    """The unit's compiled functions (a module-like namespace with the JIT module's function
    names), or ``None`` when its extension is missing, stale or disabled."""
    if unit not in _loaded:
        _loaded[unit] = _load(unit)
    return _loaded[unit]


def available(unit: str) -> bool:
    """Whether the unit runs on its ahead-of-time compiled extension in this installation."""
    return kernels(unit) is not None


def loaded() -> list[str]:
    """The units this process runs on their extension so far (what a run reports)."""
    return [u for u in UNITS if _loaded.get(u) is not None]


def module(unit: str) -> ModuleType:
    """The unit's kernels to call: the compiled extension's (:func:`kernels`), else the JIT
    module (imported, so numba with it)."""
    compiled = kernels(unit)
    return compiled if compiled is not None else importlib.import_module(UNITS[unit][0])


class lazy:  # noqa: N801 - used as a module stand-in: ``K = aot.lazy("exact")``
    """A module-level stand-in for a unit's kernels, resolved by :func:`module` at the first
    attribute read (so that importing the caller loads neither numba nor the extension)."""

    def __init__(self, unit: str) -> None:
        self._unit = unit

    def __getattr__(self, name: str) -> Any:
        value = getattr(module(self._unit), name)
        setattr(self, name, value)  # later reads are plain attribute reads
        return value


@contextmanager
def jit_only(*units: str) -> Iterator[None]:
    """Run the enclosed code on the JIT kernels of ``units`` (default: every unit), as an
    installation without the extensions would (for comparisons; kernels already resolved by
    a problem or a :class:`lazy` stand-in keep what they resolved)."""
    names = units or tuple(UNITS)
    saved = {u: _loaded[u] for u in names if u in _loaded}
    for u in names:
        _loaded[u] = None
    try:
        yield
    finally:
        for u in names:
            _loaded.pop(u, None)
        _loaded.update(saved)
