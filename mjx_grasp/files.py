"""Writing files whole or not at all: a temporary file beside the target, then a rename."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable


def replace_with(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Write `path` through write(temporary path), then rename it into place: a reader (or a run
    killed mid-write) finds the old file or the new one, never a part. The temporary file keeps
    path's suffix, for writers that add their own (np.savez)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    return replace_with(path, lambda tmp: tmp.write_text(text))
