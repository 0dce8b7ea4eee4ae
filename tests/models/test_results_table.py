"""The results table renders cached results and replaces only its section of the doc."""

from __future__ import annotations

from myoreach_models.commands.results_table import BEGIN, END, render_table, write_section

RESULTS = [
    {
        "arch": "lda-htd",
        "dataset": "contraction-intensity",
        "protocol": "within",
        "per_subject": {"S1": 0.9371, "S2": 0.8},
        "mean_accuracy": 0.86855,
    },
    {
        "arch": "mlcnn",
        "dataset": "synthetic",
        "protocol": "paper",
        "region": "all",
        "mean_validation_accuracy": 0.9713,
        "mean_accuracy": 0.9504,
    },
]


def test_render_table():
    table = render_table(RESULTS)
    lines = table.splitlines()
    assert lines[0].startswith("| architecture | within S1 | within S2 | within mean |")
    assert "| lda-htd | 93.7 | 80.0 | **86.9** |" in table
    assert "97.1 / 95.0" in table
    assert lines[-1].startswith("| LibEMG LDA+HTD (reference) | 93.3 | 79.2 | 87.7 |")


def test_write_section_keeps_the_rest(tmp_path):
    doc = tmp_path / "c.md"
    doc.write_text(f"# T\n\nintro\n\n{BEGIN}\nold\n{END}\n\nafter\n")
    write_section(doc, "NEW")
    text = doc.read_text()
    assert "old" not in text and "NEW" in text
    assert text.startswith("# T\n\nintro\n") and text.endswith("after\n")
    fresh = tmp_path / "d.md"
    write_section(fresh, "X")
    assert BEGIN in fresh.read_text() and "X" in fresh.read_text()
