"""Builds the ahead-of-time compiled kernel extensions (geardyn.aot); everything else about the
package is in pyproject.toml.

Each extension is built by numba's pycc in a process of its own (``geardyn._aot_build``
run as ``__main__ UNIT DIR``), as many at once as the machine has cores. A unit that cannot
be built (no C compiler, a numba without pycc) gives one warning and the install goes on
without it: its kernels then compile on first use (JIT), as before. ``GEARDYN_AOT=0`` at
install time builds none.
"""

import os
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext as _build_ext

HERE = Path(__file__).resolve().parent
SRC = HERE / "src"
#: unit -> extension module (as geardyn.aot.UNITS; read without importing geardyn), the
#: longest builds first so that two cores finish together
UNITS = {"exact": "geardyn._aot_exact", "newmark": "geardyn._aot_newmark",
         "hb": "geardyn._aot_hb", "analysis": "geardyn._aot_analysis"}


class build_ext(_build_ext):  # noqa: N801 - setuptools' command name
    """Builds every unit's extension with pycc, in parallel processes, or warns and goes on
    without the ones that fail."""

    def build_extensions(self):
        units = {ext.name: unit for unit, name in UNITS.items() for ext in self.extensions
                 if ext.name == name}
        with ThreadPoolExecutor(max_workers=max(1, min(len(units), os.cpu_count() or 1))) as ex:
            results = list(ex.map(self._build_unit, units.values(), units.keys()))
        for name, error in zip(units, results, strict=True):
            if error is not None:
                print(f"geardyn: {name} not built ({error}); those kernels compile on first "
                      "use", file=sys.stderr)
                self.extensions = [e for e in self.extensions if e.name != name]

    def _build_unit(self, unit, name):
        target = Path(self.get_ext_fullpath(name))
        with tempfile.TemporaryDirectory(prefix=f"geardyn-aot-{unit}-") as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "jit")}
            # the path goes in by hand: pip's build environment drops from sys.path what the
            # installed site adds (an earlier editable install adds src/ itself)
            code = (f"import runpy, sys; sys.path.insert(0, {str(SRC)!r}); "
                    "runpy.run_module('geardyn._aot_build', run_name='__main__')")
            try:
                subprocess.run([sys.executable, "-c", code, unit, tmp], env=env, check=True,
                               capture_output=True, text=True)
            except subprocess.CalledProcessError as exc:
                lines = (exc.stderr or "").strip().splitlines()
                return (lines[-1] if lines else f"exit status {exc.returncode}")
            except OSError as exc:
                return repr(exc)
            built = list(Path(tmp).glob(name.rsplit(".", 1)[1] + ".*"))
            if not built:
                return "no extension written"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(built[0], target)
        return None


EXTENSIONS = ([] if os.environ.get("GEARDYN_AOT") == "0" else
              [Extension(name, sources=[]) for name in UNITS.values()])

setup(ext_modules=EXTENSIONS, cmdclass={"build_ext": build_ext})
