"""docs/faults.md is generated (`make faults`, `make soak`): rendered again from the JSON files beside it, it
is the same page, so an edit made to the page and not to test/faults/faults_template.md (which the next
`make faults` or `make soak` would silently undo) fails here."""

import pathlib
import shutil

from faults import report

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"


def test_docs_faults_md_is_what_its_json_renders(tmp_path):
    for name in ("faults.json", "faults_before_fix.json", "soak.json"):
        if (DOCS / name).exists():
            shutil.copy(DOCS / name, tmp_path / name)
    report.render(tmp_path)
    assert (tmp_path / "faults.md").read_text() == (DOCS / "faults.md").read_text()
