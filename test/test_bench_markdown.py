"""`make bench` writes docs/benchmarks.md from what the benchmarks measured (bench/run_all.py --markdown):
each benchmark's section replaced in place, the rest of the page kept, a new benchmark appended."""

import importlib.util
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("run_all", REPO / "bench" / "run_all.py")
run_all = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(run_all)


def cells(markdown_line: str) -> list[str]:
    """A Markdown table row's cells, ``\\|`` and ``\\*`` read back as ``|`` and ``*``."""
    marker = "\0"
    inner = markdown_line.replace("\\|", marker).strip().removeprefix("|").removesuffix("|")
    return [cell.strip().replace(marker, "|").replace("\\*", "*") for cell in inner.split("|")]


def test_markdown_table_has_every_key_as_a_column_and_survives_pipes():
    rows = [{"run": "a | b", "wall (s)": 1.23456}, {"run": "J* c", "load": 2}]
    lines = run_all.markdown_table(rows).splitlines()
    assert cells(lines[0]) == ["run", "wall (s)", "load"]
    assert set(lines[1]) <= set("|-") and lines[1].count("|") == 4
    assert cells(lines[2]) == ["a | b", "1.235", ""]
    assert cells(lines[3]) == ["J* c", "", "2"] and "J\\* c" in lines[3]
    assert len(lines) == 4


def test_a_section_is_replaced_in_place_and_the_rest_of_the_page_kept():
    prose = "# Benchmarks\n\nProse that stays.\n\n"
    first = "<!-- bench_a -->\nold a\n<!-- /bench_a -->"
    second = "\n\nbetween\n\n<!-- bench_b -->\nold b\n<!-- /bench_b -->\n\ntail\n"
    page = prose + first + second
    new = "<!-- bench_a -->\nnew a\n<!-- /bench_a -->"
    assert run_all.with_section(page, "bench_a", new) == prose + new + second
    appended = run_all.with_section(page, "bench_c", "<!-- bench_c -->\nc\n<!-- /bench_c -->")
    assert appended.startswith(page.rstrip("\n")) and appended.endswith(
        "<!-- bench_c -->\nc\n<!-- /bench_c -->\n"
    )
    # A name that is a prefix of another's does not take the other's section.
    assert run_all.with_section(page, "bench", "x").startswith(page.rstrip("\n"))


def test_main_writes_the_measured_rows_into_the_page(tmp_path, monkeypatch):
    benches = tmp_path / "bench"
    benches.mkdir()
    (benches / "bench_fake.py").write_text("def run():\n    return [{'case': 'one', 'us': 12.5}]\n")
    (benches / "bench_other.py").write_text("def run():\n    raise AssertionError('not selected')\n")
    monkeypatch.setattr(run_all, "HERE", benches)
    monkeypatch.syspath_prepend(str(benches))
    page = tmp_path / "benchmarks.md"
    kept = "# Benchmarks\n\nhand-written\n\n<!-- bench_other -->\nlast run's table\n<!-- /bench_other -->\n"
    page.write_text(kept)
    assert run_all.main(["--markdown", str(page), "fake"]) == 0
    text = page.read_text()
    assert text.startswith(kept.rstrip("\n"))
    section = text[text.index("<!-- bench_fake -->") :]
    assert section.rstrip().endswith("<!-- /bench_fake -->")
    assert "load average" in section and "Measured" in section
    table = [line for line in section.splitlines() if line.startswith("|")]
    assert [cells(line) for line in table[:1] + table[2:]] == [["case", "us"], ["one", "12.5"]]
    assert run_all.main(["--markdown", str(page), "fake"]) == 0  # a second run replaces, not appends
    assert page.read_text().count("<!-- bench_fake -->") == 1
