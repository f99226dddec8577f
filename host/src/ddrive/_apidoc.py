"""The API reference of docs/host.md §3, generated from the docstrings and type hints.

``python -m ddrive._apidoc`` prints it; ``--write`` puts it between the ``api:begin`` and
``api:end`` markers of docs/host.md; ``--check`` exits 1 when the page is stale.
host/tests/test_apidoc.py runs the check, and fails on an exported name without a
docstring or with type hints that do not resolve. No network, no dependency: ``inspect``.
"""

from __future__ import annotations

import enum
import inspect
import sys
import typing
from pathlib import Path
from typing import Any

BEGIN = "<!-- api:begin -->"
END = "<!-- api:end -->"
DOC = Path(__file__).resolve().parents[3] / "docs" / "host.md"


def exported() -> dict[str, Any]:
    """Every name of ``ddrive.__all__`` but ``__version__``, resolved, in order."""
    import ddrive

    return {n: getattr(ddrive, n) for n in sorted(ddrive.__all__, key=str.lower)
            if not n.startswith("__")}


def first_paragraph(obj: object) -> str:
    doc = inspect.getdoc(obj) or ""
    return " ".join(doc.split("\n\n", 1)[0].split())


def members(cls: type) -> list[tuple[str, Any]]:
    """The public methods and properties ``cls`` defines or documents itself."""
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_") or not (
            inspect.isfunction(value) or isinstance(value, property) or (hasattr(value, "__get__")
            and getattr(value, "__doc__", None) and not isinstance(value, str | int | float))
        ):
            continue
        out.append((name, value))
    return out


def signature(obj: Any) -> str:
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return ""


def render() -> str:
    lines: list[str] = []
    for name, obj in exported().items():
        if isinstance(obj, type) and issubclass(obj, enum.Enum):
            values = ", ".join(m.name for m in obj)
            lines.append(f"- **`{name}`** ({obj.__mro__[1].__name__}: {values}): "
                         f"{first_paragraph(obj)}")
        elif isinstance(obj, type) and issubclass(obj, BaseException):
            base = obj.__mro__[1].__name__
            lines.append(f"- **`{name}`** ({base}): {first_paragraph(obj)}")
        elif isinstance(obj, type):
            init = signature(obj).replace("(self, ", "(")
            lines.append(f"- **`{name}{init}`**: {first_paragraph(obj)}")
            if name in ("Robot", "GoalHandle", "SimClock", "Clock", "GoalResult"):
                for mname, member in members(obj):
                    target = member.fget if isinstance(member, property) else member
                    sig = "" if isinstance(member, property) else signature(target)
                    lines.append(f"  - `{mname}{sig}`: {first_paragraph(member)}")
        elif callable(obj) and inspect.isfunction(obj):
            lines.append(f"- **`{name}{signature(obj)}`**: {first_paragraph(obj)}")
        else:
            lines.append(f"- **`{name}`** = `{obj!r}`".replace("typing.", ""))
    return "\n".join(lines)


def problems() -> list[str]:
    """Exported names without a docstring, or whose type hints do not resolve."""
    out = []
    for name, obj in exported().items():
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if not (inspect.getdoc(obj) or "").strip():
            out.append(f"{name}: no docstring")
        targets = [obj] + ([v.fget if isinstance(v, property) else v for _, v in members(obj)]
                           if inspect.isclass(obj) else [])
        for target in targets:
            if target is None or not callable(target):
                continue
            try:
                typing.get_type_hints(target)
            except Exception as exc:
                out.append(f"{name}.{getattr(target, '__name__', '?')}: get_type_hints: {exc}")
            if inspect.isclass(obj) and target is not obj and not (inspect.getdoc(target) or ""):
                out.append(f"{name}.{getattr(target, '__name__', '?')}: no docstring")
    return out


def page_with(reference: str, page: str) -> str:
    head, rest = page.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{reference}\n{END}{tail}"


def main(argv: list[str]) -> int:
    page = DOC.read_text()
    new = page_with(render(), page)
    if "--write" in argv:
        DOC.write_text(new)
        return 0
    if "--check" in argv:
        if new != page:
            print(f"{DOC} is stale: run python -m ddrive._apidoc --write", file=sys.stderr)
            return 1
        return 0
    print(render())
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
