"""Writing results to disk, each file whole or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["write_csv", "atomic_path"]


def _plain_mode(path: Path) -> int:
    """The permission bits a plain ``open(path, "w")`` would leave: an
    existing file's own, else read-write for all the umask lets through.
    (A temporary file is made readable by its owner only, and replacing
    the target with it would otherwise hand the results to no one else.)"""
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


class atomic_path:
    """A temporary path beside ``path`` that replaces it on success and is
    removed on failure: ``with atomic_path(p) as tmp: write(tmp)``. The
    file ends with the permissions a plain write would give it."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}-", suffix=self.path.suffix)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            os.chmod(self.tmp, _plain_mode(self.path))
            os.replace(self.tmp, self.path)
        elif self.tmp.exists():
            self.tmp.unlink()


def write_csv(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Writes a data frame as CSV (no index) atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)
    return path
