"""docs/interfaces.md lists every node's parameters as the nodes declare them: the table is what
tools/document_parameters.py writes from the declarations (run it after changing a parameter)."""

import importlib.util
import pathlib

from ff_bringup.parameters_cli import describe

REPO = pathlib.Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location(
    "document_parameters", REPO / "tools" / "document_parameters.py"
)
generator = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(generator)


def test_interfaces_page_has_the_nodes_parameter_table():
    page = generator.PAGE.read_text()
    assert generator.page_with_table(page) == page, (
        "docs/interfaces.md's parameters differ from the nodes': run python tools/document_parameters.py"
    )


def test_every_declared_parameter_is_a_row_with_its_type():
    """Independently of the generator's grouping: each (node, parameter, type) appears in the page."""
    page = generator.PAGE.read_text()
    rows = {}
    for line in page[page.index(generator.BEGIN) : page.index(generator.END)].splitlines():
        if line.startswith("| `"):
            name, kind, nodes = (cell.strip() for cell in line.strip("|").split(" | ")[:3])
            for node in nodes.split(", "):
                rows.setdefault(name.strip("`"), set()).add((kind, node.strip("`")))
    executables = generator.node_executables()
    assert {executable for _, executable in executables} >= {"teleop_node", "sim_node", "planner_node"}
    for package, executable in executables:
        for row in describe(package, executable):
            assert {(row["type"], executable), (row["type"], "every node")} & rows.get(row["name"], set()), (
                f"{executable}'s {row['name']} ({row['type']}) is not in docs/interfaces.md"
            )
