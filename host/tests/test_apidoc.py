"""docs/host.md's API reference is generated (ddrive._apidoc): never stale, and every
exported name has a docstring and type hints that resolve (issue 28)."""

from __future__ import annotations

import pytest

from ddrive import _apidoc


def test_every_exported_name_has_a_docstring_and_resolvable_type_hints() -> None:
    assert _apidoc.problems() == []


def test_the_generated_reference_in_docs_host_md_is_up_to_date() -> None:
    page = _apidoc.DOC.read_text()
    assert _apidoc.page_with(_apidoc.render(), page) == page, (
        "docs/host.md is stale: run `python -m ddrive._apidoc --write` in host/"
    )


def test_the_check_finds_a_missing_docstring(monkeypatch: pytest.MonkeyPatch) -> None:
    import ddrive

    def undocumented() -> None:
        pass

    monkeypatch.setattr(ddrive, "__all__", [*ddrive.__all__, "undocumented"])
    monkeypatch.setattr(ddrive, "undocumented", undocumented, raising=False)
    assert "undocumented: no docstring" in _apidoc.problems()
