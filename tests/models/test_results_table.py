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
    # synthetic columns come first, whatever the order of the results
    head = "| architecture | synthetic paper (all) val / ext | within S1 | within S2 |"
    head += " within mean |"
    assert lines[0] == head
    assert "| lda-htd |  | 93.7 | 80.0 | **86.9** |" in table
    assert "| mlcnn | 97.1 / 95.0 |  |  |  |" in table
    assert lines[-1] == "| LibEMG LDA+HTD (reference) |  | 93.3 | 79.2 | 87.7 |"


def test_whole_cache_renders_every_cached_run_in_arch_order(tmp_path):
    import json

    import typer
    from typer.testing import CliRunner

    from myoreach_models.commands.results_table import register

    cache = tmp_path / "cache"
    cache.mkdir()
    tuned = {**RESULTS[1], "arch": "mlcnn (tuned)", "mean_accuracy": 0.5}
    for i, r in enumerate([*RESULTS, tuned]):
        (cache / f"run{i}.json").write_text(json.dumps(r))
    app = typer.Typer()
    register(app)
    app.command("noop")(lambda: None)  # a second command keeps the sub-command names
    doc = tmp_path / "doc.md"
    args = ["results-table", "--whole-cache", "--cache", str(cache), "--out", str(doc)]
    res = CliRunner().invoke(app, [*args, "--archs", "mlcnn,lda-htd"])
    assert res.exit_code == 0, res.output
    rows = [line.split(" |")[0] for line in doc.read_text().splitlines() if line.startswith("| ")]
    assert rows == [
        "| architecture",
        "| mlcnn",
        "| mlcnn (tuned)",
        "| lda-htd",
        "| LibEMG LDA+HTD (reference)",
    ]
    assert "97.1 / 50.0" in doc.read_text()
    res = CliRunner().invoke(app, [*args[:3], str(tmp_path / "x")])
    assert res.exit_code == 2 and "no such directory" in res.output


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
