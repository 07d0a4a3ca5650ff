"""A git revision checked out beside the working tree, for the benchmarks that compare two."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """The ``src`` folder of ``rev`` in a temporary ``git worktree`` (removed on exit)."""
    wt = Path(tempfile.mkdtemp(prefix="flexarm-baseline-")) / "tree"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev],
        check=True,
        capture_output=True,
    )
    try:
        yield wt / "src"
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
            capture_output=True,
        )
        shutil.rmtree(wt.parent, ignore_errors=True)
