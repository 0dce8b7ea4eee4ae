"""``myoreach results-table``: every architecture × protocol on the synthetic protocol data,
the real subjects and the real multi-day recordings, as a Markdown table written into
``docs/classifiers.md``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from myoreach_models.commands.common import (
    err_console,
    fail,
    parse_hyperparameters,
    parse_subjects,
    user_errors,
)
from myoreach_models.commands.evaluate import (
    LIBEMG_REFERENCE,
    MVC_SYNTHETIC_ONLY,
    run_evaluation,
    strict_json,
)

BEGIN = "<!-- results-table:begin -->"
END = "<!-- results-table:end -->"
DEFAULT_ARCHS = "mlcnn,cnn,mlcnn-robust,lda-htd,lda-htd-log,svm-td7-log"
#: The MultiDay runs of the table: the README's development split; plain, with one second of
#: each recording as its day's calibration (normalisation), and with that calibration also
#: moving an LDA's class means (adaptation: LDA rows only). (calibration [s], adapt) each.
MULTIDAY_TRAIN, MULTIDAY_TEST = list(range(1, 31)), list(range(31, 61))
MULTIDAY_RUNS: tuple[tuple[float, bool], ...] = ((0.0, False), (1.0, False), (1.0, True))


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def _column_rank(column: tuple[str, str]) -> tuple[int, str]:
    """Synthetic all, L, M, R first, then within and level50 (subjects, then the mean)."""
    key = column[0]
    for i, prefix in enumerate(("syn-all", "syn-L", "syn-M", "syn-R")):
        if key == prefix:
            return (i, "")
    p, _, unit = key.partition("-")
    base = {"within": 10, "level50": 20, "xday": 30}.get(p, 40)
    return (base + (1 if unit == "mean" else 0), unit)


def cached_results(cache: Path, archs: list[str]) -> list[dict[str, Any]]:
    """Every cached run in ``cache``, rows in the order of ``archs`` (by base name, a
    ``(label)`` suffix ignored; other architectures after them, by name)."""
    results = [json.loads(f.read_text()) for f in sorted(cache.glob("*.json"))]

    def rank(r: dict[str, Any]) -> tuple[int, str]:
        base = str(r["arch"]).split(" (")[0]
        return (archs.index(base) if base in archs else len(archs), str(r["arch"]))

    return sorted(results, key=rank)


def render_table(results: list[dict[str, Any]]) -> str:
    """Markdown: one row per architecture, one column per (data set, protocol, unit)."""
    columns: list[tuple[str, str]] = []  # (key, header)
    cells: dict[str, dict[str, str]] = {}
    for r in results:
        arch = r["arch"]
        row = cells.setdefault(arch, {})
        if r["dataset"] == "multiday":
            cal = r.get("calibration_s") or 0
            key = f"xday-{r['train_days']}-{r['test_days']}-{cal:g}"
            header = f"multiday {r['train_days']} → {r['test_days']}" + (
                f", calibration {cal:g} s" + (" + adapted" if r.get("adapted") else "")
                if cal
                else ""
            )
            if r.get("adapted"):
                key += "a"
            if (key, header) not in columns:
                columns.append((key, header))
            row[key] = f"**{_fmt(r['mean_accuracy'])}**"
            if r.get("uncalibrated_accuracy") is not None:  # the same windows, no calibration
                row[key] += f" ({_fmt(r['uncalibrated_accuracy'])})"
        elif r["dataset"] == "synthetic":
            key = f"syn-{r['region']}"
            header = f"synthetic paper ({r['region']}) val / ext"
            row[key] = f"{_fmt(r['mean_validation_accuracy'])} / {_fmt(r['mean_accuracy'])}"
            if (key, header) not in columns:
                columns.append((key, header))
        else:
            p = r["protocol"]
            for s, acc in r["per_subject"].items():
                key = f"{p}-{s}"
                if (key, f"{p} {s}") not in columns:
                    columns.append((key, f"{p} {s}"))
                row[key] = _fmt(acc)
            if (f"{p}-mean", f"{p} mean") not in columns:
                columns.append((f"{p}-mean", f"{p} mean"))
            row[f"{p}-mean"] = f"**{_fmt(r['mean_accuracy'])}**"
    columns.sort(key=_column_rank)
    lines = [
        "| architecture | " + " | ".join(h for _, h in columns) + " |",
        "|---|" + "---:|" * len(columns),
    ]
    for arch, row in cells.items():
        lines.append(f"| {arch} | " + " | ".join(row.get(k, "") for k, _ in columns) + " |")
    ref_row = []
    for k, _ in columns:
        p, _, s = k.partition("-")
        ref = LIBEMG_REFERENCE.get(p, {})
        if s == "mean" and ref:
            ref_row.append(_fmt(sum(ref.values()) / len(ref)))
        else:
            ref_row.append(_fmt(ref[s]) if s in ref else "")
    if any(ref_row):
        lines.append("| LibEMG LDA+HTD (reference) | " + " | ".join(ref_row) + " |")
    return "\n".join(lines)


def write_section(path: Path, body: str) -> None:
    """Replace the text between the results markers of ``path`` (append them if absent)."""
    text = path.read_text() if path.exists() else "# Intent classifiers\n"
    block = f"{BEGIN}\n{body}\n{END}"
    if BEGIN in text and END in text:
        head, _, rest = text.partition(BEGIN)
        _, _, tail = rest.partition(END)
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def results_table_cmd(
    real_data: Annotated[
        Path | None, typer.Option(help="ContractionIntensity directory (S{n}.npz).")
    ] = None,
    synthetic_data: Annotated[
        Path | None, typer.Option(help="Directory of synthetic protocol recordings.")
    ] = None,
    multiday_data: Annotated[
        Path | None,
        typer.Option(
            help="MultiDay directory (D*.npz): cross-day 1-30 → 31-60, plain, with a 1 s "
            "calibration, and with it adapting an LDA."
        ),
    ] = None,
    archs: Annotated[str, typer.Option(help="Comma-separated architectures.")] = DEFAULT_ARCHS,
    subjects: Annotated[str, typer.Option(help="Real subjects.")] = "1-3",
    regions: Annotated[str, typer.Option(help="Synthetic: comma-separated of all,L,M,R.")] = "all",
    epochs: Annotated[int | None, typer.Option(help="Network epochs.")] = None,
    patience: Annotated[
        int | None, typer.Option(help="Network early-stopping patience (default 8).")
    ] = None,
    increment: Annotated[int | None, typer.Option(help="Synthetic window step.")] = None,
    cache: Annotated[
        Path, typer.Option(help="Per-run JSON results are kept (and reused) here.")
    ] = Path("results"),
    out: Annotated[Path, typer.Option(help="Markdown file to update.")] = Path(
        "docs/classifiers.md"
    ),
    settle: Annotated[
        float | None,
        typer.Option(help="Synthetic: transition left out after each cue change [s] (1.0)."),
    ] = None,
    hp: Annotated[
        str | None,
        typer.Option("--hp", help="Network hyperparameters (JSON object or file), all archs."),
    ] = None,
    label: Annotated[
        str | None,
        typer.Option(help="Row name suffix for these runs, e.g. 'tuned' → 'mlcnn (tuned)'."),
    ] = None,
    mvc: Annotated[
        bool,
        typer.Option(
            "--mvc",
            help="Synthetic: divide each channel by its date group's MVC (rows 'arch (MVC)').",
        ),
    ] = False,
    seed: Annotated[
        int,
        typer.Option(help="Seed of the models' training (splits fixed); not 0 needs --label."),
    ] = 0,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    only_cached: Annotated[
        bool, typer.Option(help="Render the cached runs only; skip (do not run) missing ones.")
    ] = False,
    whole_cache: Annotated[
        bool,
        typer.Option(help="Render every run in --cache (any options it was run with); run none."),
    ] = False,
) -> None:
    """Run (or reuse cached) evaluations and write the results table into OUT."""
    arch_list = [a.strip() for a in archs.split(",") if a.strip()]
    if whole_cache:
        if not cache.is_dir():
            fail(f"--cache {cache}: no such directory")
        try:
            table = render_table(cached_results(cache, arch_list))
        except (KeyError, ValueError) as exc:
            fail(f"unreadable cache entry in {cache}: {exc}")
        write_section(out, table)
        typer.echo(table)
        return
    if real_data is None and synthetic_data is None and multiday_data is None:
        fail("give --real-data, --synthetic-data and/or --multiday-data")
    if mvc and real_data is not None:
        fail(MVC_SYNTHETIC_ONLY)
    region_list = [r.strip() for r in regions.split(",") if r.strip()]
    if any(r not in ("all", "L", "M", "R") for r in region_list):
        fail(f"--regions must list all, L, M, R; got {regions!r}")
    runs: list[tuple[str, Path, str, str | None, float, bool]] = []
    if synthetic_data is not None:
        runs += [("synthetic", synthetic_data, "paper", r, 0.0, False) for r in region_list]
    if real_data is not None:
        runs += [
            ("contraction-intensity", real_data, p, None, 0.0, False) for p in ("within", "level50")
        ]
    if multiday_data is not None:
        if mvc:
            fail("--mvc is for the synthetic protocol; multiday has no MVC trials")
        runs += [("multiday", multiday_data, "cross-day", None, c, a) for c, a in MULTIDAY_RUNS]
    from myoreach_models.datasets.synthetic import PAPER_SETTLE_S
    from myoreach_models.factory import is_lda, uses_network

    settle_s = PAPER_SETTLE_S if settle is None else settle
    if not settle_s >= 0:
        fail("--settle must be >= 0")
    hyper = parse_hyperparameters(hp)
    if hyper is not None and not label:
        fail("--hp needs a --label (it names the rows and the cache entries)")
    if seed and not label:
        fail("--seed other than 0 needs a --label (it names the rows and the cache entries)")

    console = err_console()
    cache.mkdir(parents=True, exist_ok=True)
    results = []
    try:
        subj = parse_subjects(subjects)
        for arch in arch_list:
            for dataset, data, protocol, region, calibration_s, adapt in runs:
                if adapt and not is_lda(arch):
                    continue
                ep = epochs if uses_network(arch) and epochs else "default"
                if uses_network(arch) and patience is not None:
                    ep = f"{ep}p{patience}"
                tag = f"{dataset}_{protocol}_{region or 'subjects'}_{arch}_e{ep}"
                if dataset == "synthetic":
                    tag += f"_s{settle_s:g}" + (f"_i{increment}" if increment else "")
                if dataset == "multiday":
                    tag = tag.replace("_subjects_", "_1-30_31-60_") + f"_cal{calibration_s:g}"
                    tag += "_adapted" if adapt else ""
                if mvc:
                    tag += "_mvc"
                if label:
                    tag += f"_{label}"
                path = cache / f"{tag}.json"
                if path.exists():
                    results.append(json.loads(path.read_text()))
                    console.print(f"reusing {path}", highlight=False)
                    continue
                if only_cached:
                    console.print(f"skipping {tag} (not cached)", highlight=False)
                    continue
                console.print(f"running {tag}", highlight=False)
                res = run_evaluation(
                    dataset,
                    data,
                    protocol,
                    arch,
                    subjects=subj,
                    region=None if region in (None, "all") else region,
                    epochs=epochs,
                    increment=increment,
                    threads=threads,
                    settle=settle_s,
                    hp=hyper,
                    patience=patience,
                    mvc=mvc,
                    seed=seed,
                    train_days=MULTIDAY_TRAIN if dataset == "multiday" else None,
                    test_days=MULTIDAY_TEST if dataset == "multiday" else None,
                    calibration_s=calibration_s,
                    adapt=adapt,
                )
                suffix = ", ".join((["MVC"] if mvc else []) + ([label] if label else []))
                if suffix:
                    res["arch"] = f"{arch} ({suffix})"
                path.write_text(json.dumps(strict_json(res)))
                results.append(res)
    except user_errors() as exc:
        fail(str(exc))
    table = render_table(results)
    write_section(out, table)
    typer.echo(table)
    console.print(f"wrote the table into {out}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``results-table``."""
    app.command("results-table")(results_table_cmd)
