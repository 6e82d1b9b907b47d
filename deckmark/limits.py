"""The bounds every input is checked against before any work, in one table.

Each bound is far above what a real run needs and far below what would hang the machine or
eat its memory; a value beyond one gets a DeckmarkError that names the field, the bound and,
where it helps, what the value would have cost. Documents (YAML and JSON files) are read
through :func:`load_document`, which refuses a file too large, nested too deep, or whose
aliases would expand past ``MAX_DOCUMENT_NODES`` (a "billion laughs" file is a few hundred
bytes that expand to gigabytes), before building any Python object from it.
"""

from __future__ import annotations

import json
from typing import Any

from .errors import DeckmarkError

MAX_FRAMES_PER_LAYOUT = 100_000     # positive frames per layout in one run (about 2.5 days at 2 s a frame)
MAX_NEGATIVE_FRAMES = 100_000
MAX_IDS = 65_536                    # ids in one id list: the largest family (tagStandard52h13) holds 48,714
MIN_TAG_SIZE_M = 1e-3               # a printed tag under 1 mm (cells of 0.1 mm) cannot be printed or seen
MAX_PRINT_SIDE_M = 100.0            # a printed marker's side: a helideck's whole landing area is about 30 m
MAX_IMAGE_SIDE_PX = 8192
MAX_IMAGE_PIXELS = 4096 * 4096      # rendered pixels of one frame
MAX_SAMPLES_PER_PIXEL = 4096
MAX_SAMPLES_PER_FRAME = 2**30       # pixels x spp: Mitsuba keeps a sample's state in memory per pass
MAX_RANGE_M = 10_000.0
SEED_MAX = 2**32 - 1                # seeds are 32-bit: 0 .. 2^32 - 1, never wrapped or hashed
MAX_LOCAL_WORKERS = 1024            # worker threads of the in-process cluster: a thread and its stack each
MAX_CANDIDATE_QUADS = 10**12        # falsepos: 10^7 quads take half an hour on 2 cores; 10^12 take decades
MAX_DOCUMENT_BYTES = 16 * 2**20
MAX_DOCUMENT_DEPTH = 64
MAX_DOCUMENT_NODES = 1_000_000      # scalars, lists and mappings after aliases are expanded

LIMITS = {
    "frames per layout": MAX_FRAMES_PER_LAYOUT, "negative frames": MAX_NEGATIVE_FRAMES, "ids in a list": MAX_IDS,
    "smallest tag, m": MIN_TAG_SIZE_M, "image side, px": MAX_IMAGE_SIDE_PX, "image pixels": MAX_IMAGE_PIXELS,
    "samples per pixel": MAX_SAMPLES_PER_PIXEL, "samples per frame": MAX_SAMPLES_PER_FRAME,
    "range, m": MAX_RANGE_M, "seed": SEED_MAX, "local workers": MAX_LOCAL_WORKERS,
    "candidate quads": MAX_CANDIDATE_QUADS, "document bytes": MAX_DOCUMENT_BYTES,
    "document depth": MAX_DOCUMENT_DEPTH, "document nodes": MAX_DOCUMENT_NODES,
}


def check_seed(value: Any, *, source: str | None = None, field: str = "seed") -> int:
    """A seed as an int in 0 .. 2^32 - 1 (a larger or negative one would alias another's frames)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= SEED_MAX:
        raise DeckmarkError(f"expected a whole number from 0 to {SEED_MAX} (2^32 - 1), got {value!r}",
                            source=source, field=field)
    return value


def _yaml_measure(node: Any) -> tuple[int, int]:
    """(expanded nodes, depth) of a composed YAML node graph; aliases are shared nodes, counted
    as often as they are referenced, without expanding them (memoised per node)."""
    import yaml

    sizes: dict[int, tuple[int, int]] = {}
    # iterative post-order walk: a deep document must not hit Python's recursion limit here
    stack: list[tuple[Any, bool]] = [(node, False)]
    while stack:
        n, done = stack.pop()
        key = id(n)
        if key in sizes:
            continue
        if isinstance(n, yaml.ScalarNode):
            sizes[key] = (1, 1)
            continue
        children = ([c for kv in n.value for c in kv] if isinstance(n, yaml.MappingNode) else list(n.value))
        if not done:
            stack.append((n, True))
            stack.extend((c, False) for c in children if id(c) not in sizes)
            continue
        total, depth = 1, 1
        for c in children:
            s, d = sizes.get(id(c), (1, 1))  # a node still open here is a cycle: count it once
            total = min(total + s, MAX_DOCUMENT_NODES + 1)
            depth = max(depth, d + 1)
        sizes[key] = (total, depth)
    return sizes[id(node)]


def load_document(text: str | bytes, *, source: str, what: str) -> Any:
    """The content of a YAML or JSON document, within the document bounds.

    Parameters
    ----------
    text : str or bytes
        The file's content (bytes are decoded as UTF-8).
    source : str
        The file, for the messages.
    what : str
        What it holds ("scenario", "family"), for the messages.

    Raises
    ------
    DeckmarkError
        Not UTF-8, over ``MAX_DOCUMENT_BYTES``, nested deeper than ``MAX_DOCUMENT_DEPTH``,
        expanding past ``MAX_DOCUMENT_NODES``, or not valid YAML/JSON.
    """
    import yaml

    size = len(text)
    if size > MAX_DOCUMENT_BYTES:
        raise DeckmarkError(f"is {size / 2**20:.1f} MiB; expected a {what} file of at most "
                            f"{MAX_DOCUMENT_BYTES // 2**20} MiB", source=source)
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DeckmarkError(f"is not UTF-8 text (byte {exc.start}); expected a UTF-8 YAML or JSON {what} file",
                                source=source) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except RecursionError:
        raise DeckmarkError(f"is nested too deep to read; expected at most {MAX_DOCUMENT_DEPTH} levels",
                            source=source) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise DeckmarkError(f"not valid YAML or JSON{where}: {problem}", source=source) from None
    if node is None:
        return None
    nodes, depth = _yaml_measure(node)
    if depth > MAX_DOCUMENT_DEPTH:
        raise DeckmarkError(f"is nested {depth} levels deep; expected at most {MAX_DOCUMENT_DEPTH}", source=source)
    if nodes > MAX_DOCUMENT_NODES:
        raise DeckmarkError(f"its aliases expand to more than {MAX_DOCUMENT_NODES:,} values; expected a plain "
                            f"{what} file (an alias bomb would need gigabytes)", source=source)
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_document(node)
    except yaml.YAMLError as exc:  # a tag or key the safe constructor refuses
        raise DeckmarkError(f"not valid YAML or JSON: {str(exc).splitlines()[0]}", source=source) from None
    finally:
        loader.dispose()


def load_json_document(text: str | bytes, *, source: str, what: str) -> Any:
    """The content of a JSON document, within the size bound; deep nesting is an error, not a crash."""
    if len(text) > MAX_DOCUMENT_BYTES:
        raise DeckmarkError(f"is {len(text) / 2**20:.1f} MiB; expected a {what} file of at most "
                            f"{MAX_DOCUMENT_BYTES // 2**20} MiB", source=source)
    try:
        # decoded as UTF-8 here: json.loads would guess UTF-16 or UTF-32 from a binary file's first bytes
        return json.loads(text.decode("utf-8") if isinstance(text, bytes) else text)
    except UnicodeDecodeError as exc:
        raise DeckmarkError(f"is not UTF-8 text (byte {exc.start}); expected a UTF-8 JSON {what} file",
                            source=source) from None
    except RecursionError:
        raise DeckmarkError(f"is nested too deep to read; expected a JSON {what} file", source=source) from None
    except json.JSONDecodeError as exc:
        raise DeckmarkError(f"not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}",
                            source=source) from None
