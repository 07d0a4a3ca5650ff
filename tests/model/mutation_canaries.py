"""Mutation canaries for the model tests (docs/verification.md L7.30); a script, not a test.

    python tests/model/mutation_canaries.py [NAME ...]

Each canary copies src/ to a temporary directory, applies one deliberate bug by text
replacement, runs ``pytest tests/model`` against the copy (PYTHONPATH first) and reports
which tests newly fail compared with the unmutated baseline.  A canary whose pattern no
longer occurs in the source is reported as STALE (update its pattern).  Takes about
1–2 minutes per canary (numba recompiles the kernels in each copy).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CANARIES = {
    "gravity_sign": ("_kernels.py", "    return d.gravity * U", "    return -d.gravity * U"),
    "coriolis_fast_gradient_dropped": (
        "_kernels.py",
        "            out[N + m] += ang[a, m] * g",
        "            out[N + m] += 0.0 * ang[a, m] * g",
    ),
    "coriolis_full_theta2_term_dropped": (
        "_kernels.py",
        "    for k in range(1, N):\n        qc[k] = q[k] + 1j * h\n        S[k] -= 0.5",
        "    for k in range(2, N):\n        qc[k] = q[k] + 1j * h\n        S[k] -= 0.5",
    ),
    "tip_mass_dropped": (
        "arm.py",
        "            G += m_tip * np.outer(b_tip, b_tip)",
        "            G += 0.0 * m_tip * np.outer(b_tip, b_tip)",
    ),
    "normalisation_sqrt2": (
        "modes.py",
        "    scale = np.sqrt(rho * length / gen_mass)",
        "    scale = np.sqrt(2.0 * rho * length / gen_mass)",
    ),
    "first_order_slope_coupling_dropped": (
        "_kernels.py",
        "                z0 = Y1[0, k] + gd * Y0[1, k]",
        "                z0 = Y1[0, k]",
    ),
}


def _failures(src: Path) -> set[str]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "tests/model", "-q", "-p", "no:randomly", "-rf"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    return set(re.findall(r"^FAILED (.+?)(?: - .*)?$", out, flags=re.M))


def main(names: list[str]) -> int:
    names = names or list(CANARIES)
    with tempfile.TemporaryDirectory() as tmp:
        base_src = Path(tmp) / "base" / "src"
        shutil.copytree(ROOT / "src", base_src, ignore=shutil.ignore_patterns("__pycache__"))
        baseline = _failures(base_src)
        print(f"baseline: {len(baseline)} failing tests")
        survived = 0
        for name in names:
            file, old, new = CANARIES[name]
            src = Path(tmp) / name / "src"
            shutil.copytree(ROOT / "src", src, ignore=shutil.ignore_patterns("__pycache__"))
            path = src / "flexarm" / "model" / file
            text = path.read_text()
            if old not in text:
                print(f"{name}: STALE (pattern not found in {file})")
                continue
            path.write_text(text.replace(old, new))
            killed = sorted(_failures(src) - baseline)
            survived += not killed
            print(f"{name}: {'KILLED' if killed else 'SURVIVED'} by {len(killed)} tests")
            for t in killed[:8]:
                print(f"    {t}")
    return int(survived > 0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
