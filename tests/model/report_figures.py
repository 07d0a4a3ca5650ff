"""Run the model physics tests and print the figures they measured.

    python tests/model/report_figures.py [extra pytest args]

The figures are exactly the values the tests computed (they record them through the
``figures`` fixture of tests/conftest.py); this script only runs pytest with
``FLEXARM_FIGURES_JSON`` set and prints the JSON it wrote, grouped.  Exit status: pytest's.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import pytest

GROUPS = (
    ("Energy identity", ("energy identity",)),
    ("Skew-symmetry / Christoffel", ("skew residual", "S vs Christoffel")),
    ("Sympy model (max relative difference)", ("sympy",)),
    ("Euler-Bernoulli", ("frequency_roots", "1-link locked", "static", "De Luca")),
    ("Finite elements (relative error of f1..f3 for m = 1..5)", ("FE",)),
    ("Paper arm (locked joints)", ("paper_arm",)),
    ("Mass matrix bounds", ("M bounds", "first-order M")),
    ("Rigid limit", ("rigid",)),
)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "figures.json"
        os.environ["FLEXARM_FIGURES_JSON"] = str(out)
        code = pytest.main([str(here), "-q", "-p", "no:randomly", "--no-header", *argv])
        figures = json.loads(out.read_text()) if out.exists() else {}
    shown = set()
    for title, keys in GROUPS:
        names = [
            k for k in sorted(figures) if k not in shown and any(k.startswith(p) for p in keys)
        ]
        if not names:
            continue
        print(f"\n== {title}")
        for k in names:
            f = figures[k]
            where = f" ({f['where']})" if f.get("where") else ""
            print(f"  {k}: {_fmt(f['value'])}{where}")
            shown.add(k)
    rest = [k for k in sorted(figures) if k not in shown]
    if rest:
        print("\n== Other")
        for k in rest:
            print(f"  {k}: {_fmt(figures[k]['value'])}")
    return int(code)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
