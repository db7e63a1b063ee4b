"""The report script of benchmarks/paper: how it refreshes the tables of docs/results.md and keeps earlier rows."""

import importlib.util
import pathlib

import pandas as pd
import pytest

REPORT = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "paper" / "report.py"


@pytest.fixture(scope="module")
def report():
    spec = importlib.util.spec_from_file_location("paper_report", REPORT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


PAGE = """# Results

Intro text.

<!-- table:alpha -->
| old | table |
|---|---|
| 1 | 2 |
<!-- /table -->

Text between the tables, kept.

<!-- table:beta -->

Text after a marker whose table was never filled, kept too.

<!-- table:gamma -->
| gamma | stays |
<!-- /table -->

End.
"""


def test_fill_doc_replaces_filled_and_empty_markers_and_keeps_the_text(report, tmp_path):
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    report.fill_doc(str(page), {"alpha": "| new | A |\n", "beta": "| new | B |\n"})
    text = page.read_text()
    assert "| old | table |" not in text
    assert "<!-- table:alpha -->\n| new | A |\n<!-- /table -->" in text
    assert "<!-- table:beta -->\n| new | B |\n<!-- /table -->" in text
    assert "| gamma | stays |" in text, "a table without new rows is left as it was"
    for kept in ("Intro text.", "Text between the tables, kept.", "Text after a marker whose table was never filled", "End."):
        assert kept in text
    assert text.index("| new | B |") < text.index("Text after a marker"), "an empty marker's table goes right after it"
    report.fill_doc(str(page), {"alpha": "| new | A |\n", "beta": "| new | B |\n"})
    assert page.read_text() == text, "refilling is idempotent"


def test_with_earlier_rows_keeps_only_experiments_missing_now(report, tmp_path):
    earlier = tmp_path / "runs.csv"
    pd.DataFrame({"experiment": ["a", "b", "b"], "seed": [0, 0, 1]}).to_csv(earlier, index=False)
    now = pd.DataFrame({"experiment": ["a", "a"], "seed": [0, 1]})
    merged = report.with_earlier_rows(now, str(earlier))
    assert merged.to_dict("list") == {"experiment": ["a", "a", "b", "b"], "seed": [0, 1, 0, 1]}
    assert report.with_earlier_rows(now, str(tmp_path / "missing.csv")) is now


def test_seed_list(report):
    assert report.seed_list(pd.Series([2, 0, 1, 0])) == "0,1,2"
