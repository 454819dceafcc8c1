"""Build the ahead-of-time compiled kernel extensions (:mod:`geardyn.aot`); run by ``setup.py``,
one unit per process: ``python -m geardyn._aot_build UNIT OUTPUT_DIR``.

For each unit of :data:`geardyn.aot.UNITS` and each signature of
:data:`geardyn._aot_signatures.SIGNATURES`, numba's ``pycc`` compiles a trampoline
``name__k(a0, ..., an) -> kernel(a0, ..., an)``: the kernel itself is compiled as the callee
it is in a JIT run, with its own options (``fastmath``, ``inline``), and linked in. The
extension also exports ``_stamp()``, :func:`geardyn.aot.build_stamp` of what it was built
from. Only this module imports ``numba.pycc``; nothing imports it at run time.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
import warnings
from typing import Any

import numpy as np

from geardyn import aot
from geardyn._aot_signatures import SIGNATURES


def numba_type(spec: Any) -> Any:
    """The numba type of a parsed spec (:func:`geardyn.aot.parse_spec`)."""
    from numba import from_dtype, types

    if isinstance(spec, str):
        spec = aot.parse_spec(spec)
    kind = spec[0]
    if kind == "t":  # (numba makes a tuple of equal items a UniTuple, as typeof does)
        return types.Tuple([numba_type(s) for s in spec[1]])
    if kind == "a":
        return types.Array(from_dtype(spec[1]), spec[2], "C" if spec[3] else "A",
                           readonly=not spec[4])
    return from_dtype(np.dtype(spec[1][1]))  # the NumPy scalar type of the Python ones


def _trampoline(kernel: Any, n_args: int) -> Any:
    names = ", ".join(f"a{i}" for i in range(n_args))
    namespace = {"kernel": kernel}
    exec(f"def entry({names}):\n    return kernel({names})\n", namespace)
    return namespace["entry"]


#: LLVM code model of the extensions (``GEARDYN_AOT_CODE_MODEL``; ``default`` is LLVM's own,
#: the small model): ``large`` addresses the constant pools through 64-bit offsets from the
#: GOT, as a JIT kernel addresses them by absolute 64-bit addresses. On the AMD EPYC of
#: ``benchmarks/RESULTS.md`` the small model gave the Newmark step loop a worse register
#: allocation (loop-carried values spilled): 65-72 M steps/s against 80-86 JIT, and 80-83
#: with ``large``, measured side by side in one process.
CODE_MODEL = "large"


def use_code_model(model: str) -> bool:
    """Make pycc's code generator use the LLVM code ``model`` (pycc itself fixes the
    default one); ``False``, and the default stays, where this numba's pycc has no such hook.
    It only changes how the code addresses its constants, not what it computes."""
    try:
        from numba.core import codegen
    except ImportError:
        return False
    cls = getattr(codegen, "AOTCPUCodegen", None)
    customize = getattr(cls, "_customize_tm_options", None)
    if customize is None or model == "default":
        return False
    customize = getattr(customize, "__wrapped__", customize)  # wrapped once, however often

    def with_model(self: Any, options: dict) -> None:
        customize(self, options)
        options["codemodel"] = model

    with_model.__wrapped__ = customize  # type: ignore[attr-defined]
    cls._customize_tm_options = with_model
    return True


def make_cc(unit: str, output_dir: str | None = None) -> Any:
    """The ``numba.pycc.CC`` of a unit, every export declared (not compiled yet)."""
    from numba.pycc import CC

    jit_name, ext_name, _ = aot.UNITS[unit]
    module = importlib.import_module(jit_name)
    cc = CC(ext_name.rsplit(".", 1)[1], source_module=sys.modules[__name__])
    cc.target_cpu = os.environ.get("GEARDYN_AOT_CPU", "host")
    if output_dir is not None:
        cc.output_dir = output_dir
    for name, signatures in SIGNATURES.get(unit, {}).items():
        if name in aot.DELEGATED.get(unit, {}):
            continue
        kernel = getattr(module, name)
        n_args = len(inspect.signature(kernel.py_func).parameters)
        for k, specs in enumerate(signatures):
            if len(specs) != n_args:
                warnings.warn(f"geardyn AOT: {jit_name}.{name} takes {n_args} arguments, the "
                              f"signature table gives {len(specs)}; not exported", stacklevel=2)
                continue
            args = tuple(numba_type(s) for s in specs)
            cc.export(f"{name}__{k}", args)(_trampoline(kernel, n_args))
    value = aot.build_stamp(unit)
    namespace: dict[str, Any] = {}
    exec(f"def _stamp():\n    return {value}\n", namespace)
    cc.export("_stamp", ())(namespace["_stamp"])
    return cc


def build(output_dir: str, units: list[str] | None = None) -> None:
    """Compile the extensions of ``units`` (default: all) into ``output_dir``."""
    use_code_model(os.environ.get("GEARDYN_AOT_CODE_MODEL", CODE_MODEL))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        for unit in units or list(aot.UNITS):
            make_cc(unit, output_dir).compile()


if __name__ == "__main__":  # python -m geardyn._aot_build [UNIT OUTPUT_DIR] (setup.py)
    if len(sys.argv) == 3:
        build(sys.argv[2], [sys.argv[1]])
    else:
        build(os.path.dirname(os.path.abspath(__file__)))
