"""docs/api.md is what scripts/gen_api_docs.py generates from the current docstrings."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    path = ROOT / "scripts" / "gen_api_docs.py"
    spec = importlib.util.spec_from_file_location("gen_api_docs", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_api_reference_is_up_to_date(tmp_path):
    gen = _generator()
    out = tmp_path / "api.md"
    assert gen.main(["--out", str(out)]) == 0
    fresh = out.read_text()
    current = (ROOT / "docs" / "api.md").read_text()
    assert current == fresh, "docs/api.md is out of date: run python scripts/gen_api_docs.py"
    # the public API is in it, with signatures and docstrings
    for name in ("solve_periodic", "simulate", "GearPair", "record_attractor", "bifurcation"):
        assert f"`{name}`" in fresh
    assert re.search(r" at 0x[0-9a-f]+", fresh) is None  # no memory addresses
