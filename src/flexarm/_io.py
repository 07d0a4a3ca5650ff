"""Atomic writing: a file goes to a temporary file in the same folder, then ``os.replace``;
a results folder is built as a hidden sibling (``.NAME.incomplete-XXXX``) and renamed into
place when complete, so an interrupted run leaves nothing under NAME (and at worst, after
a SIGKILL, a sibling whose name says it is incomplete)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import uuid
from pathlib import Path

from .errors import OutputExistsError

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path; on success it replaces ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def check_output_folder(target: str | os.PathLike, overwrite: bool = False) -> Path:
    """Refuse a ``target`` that is a file, or a non-empty folder unless ``overwrite``."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputExistsError(f"output {target} exists and is not a folder")
    if not overwrite and target.is_dir() and any(target.iterdir()):
        raise OutputExistsError(
            f"output folder {target} exists and is not empty; pass --overwrite "
            "(overwrite=True) to replace it, or choose another --out"
        )
    return target


@contextlib.contextmanager
def fresh_folder(target: str | os.PathLike, overwrite: bool = False):
    """Yield a temporary sibling folder; on success it becomes ``target`` (replacing an
    existing one when ``overwrite``: no stale files survive).  On any exception, including
    KeyboardInterrupt, the temporary folder is removed and ``target`` is left untouched."""
    target = check_output_folder(target, overwrite)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.incomplete-", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp creates 0700; give the folder the usual mode
        yield tmp
        check_output_folder(target, overwrite)  # it may have appeared meanwhile
        old = None
        if target.exists():
            old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
            os.rename(target, old)
        try:
            os.rename(tmp, target)
        except BaseException:
            if old is not None:
                os.rename(old, target)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
