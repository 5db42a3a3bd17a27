"""docs/configuration.md is generated from the settings' declarations and must match them exactly."""

from __future__ import annotations

from pathlib import Path

from aeromanip.params import settings_markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"


def test_configuration_doc_is_generated_from_the_declarations():
    assert DOC.read_text() == settings_markdown(), (
        "docs/configuration.md is stale: regenerate it with "
        "`python -m aeromanip.params > docs/configuration.md`"
    )
