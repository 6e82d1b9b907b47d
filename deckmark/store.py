"""Content-hashed names and atomic writes, so interrupted work resumes and nothing is half-written."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import DeckmarkError


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: equal inputs give equal text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)


def content_hash(*parts: Any, length: int = 16) -> str:
    """Hex digest (``length`` characters) of the canonical JSON of ``parts``.

    Name every output by the hash of what produced it (specification, stage code version,
    seed) so a re-run finds what is already there.
    """
    digest = hashlib.sha256(canonical_json(list(parts)).encode()).hexdigest()
    return digest[:length]


def source_version(folder: str | os.PathLike, length: int = 12) -> str:
    """Hash of the Python sources in ``folder`` (names and bytes): a stage's code version, so a
    change to its code makes its cached outputs anew."""
    h = hashlib.sha256()
    for p in sorted(Path(folder).glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:length]


def _umask_mode() -> int:
    # mkstemp creates files 0600; a finished output should have the mode any new file gets.
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


_FULL_WORDS = "cannot write (disk full); free some space and run the same command again (what was finished is kept)"


def describe_os_error(exc: OSError, path: str | os.PathLike) -> str:
    """One line for an operating-system fault on ``path``: a full disk said as such."""
    if exc.errno in DISK_FULL:
        return f"{path}: {_FULL_WORDS}"
    return f"{path}: {exc.strerror or exc.__class__.__name__}; expected a readable file in a writable folder"


def _cannot_write(path: Path, exc: OSError) -> DeckmarkError:
    if exc.errno in DISK_FULL:
        return DeckmarkError(_FULL_WORDS, source=str(path))
    return DeckmarkError(f"cannot write the file ({exc.strerror or exc}); expected a path in a writable folder",
                         source=str(path))


def _disk_full(folder: Path) -> bool:
    # A library writer (OpenEXR) reports a full disk as a RuntimeError without the errno; the
    # folder's free space tells: under 1 MiB left after a writer failed, the disk is the cause.
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 2**20


def _temp_beside(path: Path, suffix: str) -> tuple[int, str]:
    # An unwritable or impossible destination is bad input (a DeckmarkError naming the path),
    # found before anything is written.
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:
        raise _cannot_write(path, exc) from None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place.

    Raises
    ------
    DeckmarkError
        Naming ``path`` when its folder cannot be made or written to.
    """
    path = Path(path)
    fd, tmp = _temp_beside(path, ".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _cannot_write(path, exc) from None
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Pretty JSON, written atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_jsonable) + "\n")


def atomic_path(path: str | os.PathLike) -> "_AtomicPath":
    """Context manager giving a temporary path for writers that want a file name (EXR, PNG, Parquet).

    >>> with atomic_path("out/frame.exr") as tmp:   # doctest: +SKIP
    ...     write_exr(tmp, image)
    """
    return _AtomicPath(Path(path))


class _AtomicPath:
    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> Path:
        fd, tmp = _temp_beside(self.path, self.path.suffix)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                os.chmod(self.tmp, _umask_mode())
                os.replace(self.tmp, self.path)
            except OSError as err:
                self.tmp.unlink(missing_ok=True)
                raise _cannot_write(self.path, err) from None
            return
        self.tmp.unlink(missing_ok=True)
        # an OSError about another file (an input read inside the block) is not this file's
        if isinstance(exc, OSError) and (exc.errno in DISK_FULL or exc.filename in (None, str(self.tmp))):
            raise _cannot_write(self.path, exc) from None
        if isinstance(exc, Exception) and not isinstance(exc, DeckmarkError) and (
                "No space left on device" in str(exc) or _disk_full(self.path.parent)):
            raise _cannot_write(self.path, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) from None


# -- caches that verify what they vouch for ---------------------------------------------------
#
# A cache entry is trusted only when its files still are what was written: their sizes and
# SHA-256 digests are kept beside them (a manifest, written after the files) and checked
# before reuse. An entry that fails is reported once, set aside and redone.

MANIFEST_NAME = "manifest.json"


def file_digest(path: str | os.PathLike) -> dict[str, Any]:
    """``{"bytes": size, "sha256": hex digest}`` of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"bytes": size, "sha256": h.hexdigest()}


def check_digests(folder: str | os.PathLike, expected: dict[str, dict]) -> list[str]:
    """What is wrong with the files ``expected`` names (relative to ``folder``); [] when all match."""
    folder = Path(folder)
    problems = []
    for name, want in expected.items():
        try:
            got = file_digest(folder / name)
        except OSError as exc:
            problems.append(f"{name} cannot be read ({exc.strerror or exc})")
            continue
        if not isinstance(want, dict) or got["bytes"] != want.get("bytes"):
            problems.append(f"{name} has {got['bytes']} bytes, its record says "
                            f"{want.get('bytes') if isinstance(want, dict) else 'nothing'}")
        elif got["sha256"] != want.get("sha256"):
            problems.append(f"{name} is not the file that was written (its SHA-256 differs)")
    return problems


def write_manifest(folder: str | os.PathLike, names: list[str]) -> Path:
    """The manifest of ``names`` in ``folder``, written atomically after them."""
    folder = Path(folder)
    return write_json(folder / MANIFEST_NAME, {name: file_digest(folder / name) for name in names})


def verify_manifest(folder: str | os.PathLike, names: list[str]) -> list[str]:
    """What is wrong with ``folder``'s files ``names`` against its manifest; [] when all match."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST_NAME).read_text())
    except FileNotFoundError:
        return [f"{MANIFEST_NAME} is missing"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return [f"{MANIFEST_NAME} cannot be read ({exc.__class__.__name__})"]
    if not isinstance(manifest, dict) or set(names) - set(manifest):
        return [f"{MANIFEST_NAME} does not list {', '.join(sorted(set(names) - set(manifest or {})))}"]
    return check_digests(folder, {n: manifest[n] for n in names})


def _seal_digest(obj: Any, name: str | None) -> str:
    return hashlib.sha256(canonical_json(obj if name is None else [name, obj]).encode()).hexdigest()


def seal(obj: Any, name: str | None = None) -> dict[str, Any]:
    """``obj`` with the SHA-256 of its canonical JSON, for a cache file that checks itself.

    ``name`` (the cache key the file is stored under) is sealed with it, so that a valid entry
    copied over another's name fails too instead of answering for it.
    """
    return {"sha256": _seal_digest(obj, name), "content": obj}


def unseal(data: Any, name: str | None = None) -> Any:
    """The content of a :func:`seal` made with the same ``name``; ValueError when the seal does
    not match it."""
    if not isinstance(data, dict) or set(data) != {"sha256", "content"}:
        raise ValueError("not a sealed record")
    if _seal_digest(data["content"], name) != data["sha256"]:
        raise ValueError("its content does not match its seal")
    return data["content"]


@contextmanager
def claimed(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive claim on ``path`` (a lock file) while a piece of work is done.

    Two runs sharing a folder claim each frame or part before making it, and look again once
    they hold the claim, so nothing is made twice. The claim is an advisory ``flock``: the
    kernel releases it when its holder exits, killed or not, so a crashed run leaves no stale
    claim behind.
    """
    import fcntl

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(p, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def report_redo(what: str, problems: list[str]) -> None:
    """One line on stderr: a cache entry failed its check and is being redone."""
    import sys

    sys.stderr.write(f"deckmark: {what} failed its check ({'; '.join(problems)}); redoing it\n")


def check_output_folder(path: str | os.PathLike, option: str) -> None:
    """Refuse, before any work, a folder that cannot be written: a file in its place, or no write
    permission where it would be created. Creates nothing."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise DeckmarkError("is a file; expected a folder to write into", source=str(path), field=option)
    existing = next((q for q in (p, *p.parents) if q.exists()), None)
    if existing is not None and not existing.is_dir():
        raise DeckmarkError(f"{existing} is a file, not a folder; expected a writable path", source=str(path),
                            field=option)
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise DeckmarkError(f"{existing} is not writable; expected a folder this user can write into",
                            source=str(path), field=option)


def check_output_file(path: str | os.PathLike, option: str) -> None:
    """Refuse, before any work, an output path that cannot become a file (a folder, a file as folder)."""
    p = Path(path)
    if p.is_dir():
        raise DeckmarkError("is a folder; expected a file name to write", source=str(path), field=option)
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise DeckmarkError(f"{parent} is a file, not a folder; expected a writable path", source=str(path),
                                    field=option)
            break


def read_mapping(path: str | os.PathLike, *, what: str, allow_empty: bool = False) -> dict:
    """The top-level mapping of a YAML (or JSON) file, or a DeckmarkError naming the file.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file holds, for the messages ("scene", "camera", "scenario").
    allow_empty : bool
        Whether an empty file stands for an empty mapping.
    """
    from .limits import load_document

    path = Path(path)
    if not path.is_file():
        raise DeckmarkError(f"no such {what} file", source=str(path))
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DeckmarkError(f"cannot read it ({exc.strerror or exc.__class__.__name__}); expected a readable "
                            f"YAML or JSON {what} file", source=str(path)) from None
    # within the size, depth and alias bounds, in one line naming the file (deckmark/limits.py)
    data = load_document(raw, source=str(path), what=what)
    if data is None and allow_empty:
        return {}
    if not isinstance(data, dict):
        raise DeckmarkError(f"expected a mapping of {what} fields at the top level", source=str(path))
    return data
