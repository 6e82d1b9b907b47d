"""The export's output folder: built beside its place under a temporary name, then renamed.

An export that stops (bad input found late, a full disk, Ctrl-C) leaves nothing at ``-o DIR``
and removes its temporary folder; one that finishes appears whole. An existing ``DIR`` is
replaced only when asked (``--force``), and then only once the new one is complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from deckmark.errors import DeckmarkError
from deckmark.store import check_output_folder


def check_destination(out_dir: str | Path, *, force: bool, source: Path) -> Path:
    """Refuse, before any work, a destination that cannot be written or would be overwritten.

    Raises
    ------
    DeckmarkError
        ``out_dir`` is a file, unwritable, the folder being exported or one holding it, or a
        non-empty folder without ``force``.
    """
    out = Path(out_dir)
    check_output_folder(out, "-o")
    resolved, src = out.resolve(), Path(source).resolve()
    # replacing the source, or a folder holding it, would delete what is being exported
    if resolved == src or resolved in src.parents:
        raise DeckmarkError(f"is or holds the folder being exported ({source}); expected a folder apart from it",
                            source=str(out), field="-o")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise DeckmarkError("exists and is not empty; expected a new folder (or --force to replace it)",
                            source=str(out), field="-o")
    return out


@contextmanager
def staged_folder(out_dir: Path) -> Iterator[Path]:
    """A temporary folder beside ``out_dir`` that becomes ``out_dir`` when the block finishes."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    old = None
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
            os.rename(out_dir, old / out_dir.name)
        os.rename(tmp, out_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def place_file(src: Path, dst: Path, *, link: bool) -> None:
    """Put a copy of ``src`` at ``dst``, or a hard link where ``link`` and the file system allow.

    A hard link is safe against the run changing later: deckmark replaces a frame's files by
    rename, which leaves the linked content as it was.
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    if link:
        try:
            os.link(src, dst)
            return
        except OSError:
            pass    # another file system, or links not allowed: copy instead
    shutil.copyfile(src, dst)


def write_json(path: Path, obj: Any, *, indent: int | None = None) -> None:
    """JSON into the staged folder (the folder's rename makes it atomic); NaN is refused."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=indent, allow_nan=False) + "\n", encoding="utf-8")


def write_json_rows(path: Path, obj: dict | list) -> None:
    """JSON with one top-level entry a line, as the BOP toolkit writes its files (``inout.save_json``):
    readable and diffable, without a line per number."""
    if isinstance(obj, dict):
        rows = [f"  {json.dumps(str(k))}: {json.dumps(v, allow_nan=False)}" for k, v in obj.items()]
        text = "{\n" + ",\n".join(rows) + "\n}\n" if rows else "{}\n"
    else:
        rows = [f"  {json.dumps(v, allow_nan=False)}" for v in obj]
        text = "[\n" + ",\n".join(rows) + "\n]\n" if rows else "[]\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
