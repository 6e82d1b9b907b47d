"""The API reference (``make docs``): check every public docstring of ``deckmark.api``, then
build the pages with pdoc into ``docs/api/``.

A docstring problem, or any warning pdoc gives while it reads or renders the module, stops the
build with one line per problem and exit status 1. ``tests/test_api.py`` runs the same check.

Usage: ``python scripts/api_docs.py [OUT_DIR]`` (default ``docs/api``).
"""

from __future__ import annotations

import ast
import inspect
import re
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE = "deckmark.api"
_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n-+$", re.M)


def sections(doc: str) -> dict[str, str]:
    """A numpy-style docstring's sections: title -> body (the text before the first is ``""``)."""
    doc = inspect.cleandoc(doc)
    out, starts = {}, [(m.start(), m.end(), m.group("title")) for m in _SECTION.finditer(doc)
                       if len(m.group(0).split("\n")[1]) == len(m.group("title"))]
    out[""] = doc[:starts[0][0]] if starts else doc
    for i, (_, end, title) in enumerate(starts):
        stop = starts[i + 1][0] if i + 1 < len(starts) else len(doc)
        out[title] = doc[end:stop].strip("\n")
    return out


def documented_parameters(body: str) -> set[str]:
    """The names a Parameters section describes (``a, b : int`` gives a and b; ``**settings`` too)."""
    names = set()
    for line in body.splitlines():
        if line and not line[0].isspace():
            head = line.split(" : ", 1)[0]
            names.update(n.strip() for n in head.split(","))
    return names


def _variable_docstrings(module) -> dict[str, str]:
    """Module-level ``NAME = ...`` followed by a string literal: pdoc's variable docstrings."""
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    out = {}
    for a, b in zip(tree.body, tree.body[1:]):
        if (isinstance(a, (ast.Assign, ast.AnnAssign)) and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            targets = a.targets if isinstance(a, ast.Assign) else [a.target]
            out.update({t.id: b.value.value for t in targets if isinstance(t, ast.Name)})
    return out


def function_problems(name: str, func) -> list[str]:
    """What a public function's docstring lacks: a summary, Parameters naming every parameter,
    Returns where it returns something, and an Examples section with a runnable example."""
    doc = inspect.getdoc(func)
    if not doc:
        return [f"{name}: no docstring"]
    found = sections(doc)
    problems = []
    if not found[""].strip():
        problems.append(f"{name}: no summary line before the sections")
    params = []
    for p in inspect.signature(func).parameters.values():
        if p.name in ("self", "cls"):
            continue
        params.append({p.VAR_POSITIONAL: f"*{p.name}", p.VAR_KEYWORD: f"**{p.name}"}.get(p.kind, p.name))
    if params:
        if "Parameters" not in found:
            problems.append(f"{name}: takes {', '.join(params)} but has no Parameters section")
        else:
            missing = [p for p in params if p not in documented_parameters(found["Parameters"])]
            if missing:
                problems.append(f"{name}: Parameters does not describe {', '.join(missing)}")
    returns = inspect.signature(func).return_annotation
    if returns not in (None, "None", inspect.Signature.empty) and "Returns" not in found:
        problems.append(f"{name}: returns {returns} but has no Returns section")
    if ">>>" not in found.get("Examples", ""):
        problems.append(f"{name}: no Examples section with an example (>>>)")
    return problems


def docstring_problems(module) -> list[str]:
    """Every problem with the docstrings of ``module.__all__``, one line each."""
    variables = _variable_docstrings(module)
    problems = []
    if not (module.__doc__ or "").strip():
        problems.append(f"{module.__name__}: no module docstring")
    for name in module.__all__:
        obj = getattr(module, name, None)
        if obj is None:
            problems.append(f"{name}: listed in __all__ but not defined")
        elif inspect.isclass(obj):
            doc = inspect.getdoc(obj) or ""
            if not doc.strip():
                problems.append(f"{name}: no docstring")
            elif not ({"Parameters", "Attributes"} & set(sections(doc))):
                problems.append(f"{name}: a class with no Parameters or Attributes section")
            if obj.__module__ == module.__name__:  # the module's own classes: their members too
                for member, value in vars(obj).items():
                    if not member.startswith("_") and callable(getattr(value, "fget", value)) \
                            and not (inspect.getdoc(getattr(value, "fget", value)) or "").strip():
                        problems.append(f"{name}.{member}: no docstring")
        elif inspect.isfunction(obj):
            problems.extend(function_problems(name, obj))
        elif not variables.get(name, "").strip():
            problems.append(f"{name}: a constant with no docstring (a string literal after it)")
    return problems


def build(out_dir: Path) -> list[str]:
    """pdoc's pages for the API into ``out_dir``; returns the warnings pdoc gave (none is a pass)."""
    import pdoc
    import pdoc.render

    pdoc.render.configure(docformat="numpy", show_source=False, footer_text="deckmark")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(MODULE, output_directory=out_dir)
    pdoc_dir = str(Path(pdoc.__file__).parent)
    return [f"pdoc: {w.message}" for w in caught if str(w.filename).startswith(pdoc_dir)]


def main(argv: list[str]) -> int:
    import importlib

    out_dir = Path(argv[0]) if argv else ROOT / "docs" / "api"
    problems = docstring_problems(importlib.import_module(MODULE))
    if not problems:
        problems = build(out_dir)
    for line in problems:
        print(f"error: {line}", file=sys.stderr)
    if problems:
        return 1
    print(f"wrote {out_dir / 'deckmark' / 'api.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
