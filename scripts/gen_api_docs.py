"""Write ``docs/api.md``, the API reference, from the docstrings of the public API.

Usage: ``python scripts/gen_api_docs.py [--out PATH] [--check]``

What is documented: ``geardyn.__all__`` first, then every module of the package that declares
``__all__`` (the command-line modules ``geardyn.cli.*`` and private modules excepted), in
name order. For each public name: a class (its signature, docstring, and its public methods
and properties with their own signatures and docstrings), a function (signature and
docstring) or a constant (its value). A name a module re-exports is documented once, where it
first appears, and referred to from the others. Signatures come from :func:`inspect.signature`
with memory addresses removed, so the output depends only on the source.

``--check`` writes nothing and exits with status 1 if the file differs from what would be
generated (``tests/test_api_docs.py`` does the same, so the reference cannot fall behind the
code).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import pkgutil
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "api.md"
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")

HEADER = """# API reference

Generated from the docstrings by `python scripts/gen_api_docs.py`; do not edit by hand (the
test suite checks that this file matches the code). The guide is `docs/guide.md`, the theory
`docs/theory.md`.
"""


#: where a module was imported from (a repr like ``<module 'x' from '/path/x.py'>``): the
#: reference must not depend on the checkout it was generated in
_MODULE_PATH = re.compile(r" from '[^']*'")


def _clean(text: str) -> str:
    return _MODULE_PATH.sub("", _ADDRESS.sub("", text))


def public_modules() -> list[str]:
    """``geardyn`` and every non-CLI, non-private submodule that declares ``__all__``."""
    import geardyn

    names = ["geardyn"]
    for info in pkgutil.walk_packages(geardyn.__path__, "geardyn."):
        parts = info.name.split(".")
        if parts[1] == "cli" or any(p.startswith("_") for p in parts):
            continue
        mod = importlib.import_module(info.name)
        if getattr(mod, "__all__", None):
            names.append(info.name)
    return ["geardyn"] + sorted(names[1:])


def _signature(obj: object) -> str | None:
    target = getattr(obj, "py_func", obj)  # numba dispatchers
    try:
        return _clean(str(inspect.signature(target)))
    except (TypeError, ValueError):
        return None


def _doc(obj: object) -> str:
    doc = inspect.getdoc(obj)
    return _clean(doc.strip()) if doc else "*(no docstring)*"


def _anchor(module: str, name: str) -> str:
    return re.sub(r"[^a-z0-9-]", "", f"{module}-{name}".lower().replace(".", "-"))


def _members(cls: type) -> list[tuple[str, object]]:
    out = []
    for name, value in cls.__dict__.items():
        if name.startswith("_"):
            continue
        if isinstance(value, property | staticmethod | classmethod) or inspect.isfunction(value):
            out.append((name, value))
    return out


def _class(lines: list[str], module: str, name: str, cls: type) -> None:
    sig = _signature(cls) or "(...)"
    lines += [f"### class `{name}` {{#{_anchor(module, name)}}}", "",
              "```python", f"{name}{sig}", "```", "", _doc(cls), ""]
    for mname, value in _members(cls):
        if isinstance(value, property):
            lines += [f"- **`{mname}`** (property): " + _doc(value.fget).replace("\n", "\n  ")]
            continue
        func = value.__func__ if isinstance(value, staticmethod | classmethod) else value
        msig = _signature(func) or "(...)"
        kind = " (classmethod)" if isinstance(value, classmethod) else (
            " (staticmethod)" if isinstance(value, staticmethod) else "")
        lines += [f"- **`{mname}{msig}`**{kind}: " + _doc(func).replace("\n", "\n  ")]
    if _members(cls):
        lines.append("")


def _function(lines: list[str], module: str, name: str, func: object) -> None:
    sig = _signature(func) or "(...)"
    lines += [f"### `{name}` {{#{_anchor(module, name)}}}", "",
              "```python", f"{name}{sig}", "```", "", _doc(func), ""]


def _constant(lines: list[str], module: str, name: str, value: object) -> None:
    text = _clean(repr(value))
    if len(text) > 200:
        text = text[:197] + "..."
    lines += [f"### `{name}` {{#{_anchor(module, name)}}}", "", "```python",
              f"{name} = {text}", "```", ""]


def generate() -> str:
    """The Markdown text of ``docs/api.md``."""
    lines = [HEADER]
    seen: dict[int, tuple[str, str]] = {}
    modules = public_modules()
    lines += ["## Modules", ""]
    lines += [f"- [`{m}`](#{_anchor(m, 'module')})" for m in modules]
    lines.append("")
    for modname in modules:
        mod = importlib.import_module(modname)
        lines += [f"## `{modname}` {{#{_anchor(modname, 'module')}}}", ""]
        mdoc = inspect.getdoc(mod)
        if mdoc:
            lines += [_clean(mdoc.strip()), ""]
        for name in mod.__all__:
            if name.startswith("__"):
                if name == "__version__":
                    continue
            obj = getattr(mod, name)
            key = id(obj)
            documentable = inspect.isclass(obj) or callable(obj)
            if documentable and key in seen:
                where, first = seen[key]
                lines += [f"- `{name}`: see [`{where}.{first}`](#{_anchor(where, first)})", ""]
                continue
            if inspect.isclass(obj):
                _class(lines, modname, name, obj)
            elif callable(obj):
                _function(lines, modname, name, obj)
            else:
                _constant(lines, modname, name, obj)
            if documentable:
                seen[key] = (modname, name)
    text = "\n".join(lines)
    text = re.sub(r"\n{3,}", "\n\n", text).rstrip() + "\n"
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if the file is not up to date (write nothing)")
    args = ap.parse_args(argv)
    text = generate()
    if args.check:
        current = args.out.read_text() if args.out.exists() else ""
        if current != text:
            print(f"{args.out} is out of date: run python scripts/gen_api_docs.py",
                  file=sys.stderr)
            return 1
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
