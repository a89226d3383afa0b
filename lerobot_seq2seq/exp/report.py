"""Tables from an experiment's records (`seq2seq-exp report`): one row per variant (and demonstration
count), one column per evaluation cell, each "**mean** ± std (seed / seed / seed)" in percent, then every
seed's count with its 95% Wilson interval. A document holds a generated table between two markers,

    <!-- seq2seq-exp: NAME -->
    ... (generated: do not edit by hand)
    <!-- end seq2seq-exp: NAME -->

which `write_section` rewrites and `stale_sections` checks; the prose around them stays hand-written.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

RECORDS_DIR = Path("docs") / "results" / "records"  # where published records live, beside the document


class ReportError(ValueError):
    """Records or a document that cannot be reported on; the message says what to do."""


def load_records(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ReportError(f"{path}: no records (run `seq2seq-exp run SPEC` first, or pass --records)")
    payload: dict[str, Any] = json.loads(path.read_text())
    if "records" not in payload or "name" not in payload:
        raise ReportError(f"{path}: not a seq2seq-exp records file (no 'name' / 'records')")
    return payload


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def table(payload: dict[str, Any]) -> str:
    """The Markdown of the records `payload`: the summary table and each seed's Wilson interval."""
    records = payload["records"]
    variants = list(dict.fromkeys(r["variant"] for r in records))
    cells = list(dict.fromkeys(r["cell"] for r in records))
    demos = list(dict.fromkeys(r["demos"] for r in records))
    several = len(demos) > 1
    head = ["policy", *(["demonstrations"] if several else []), *cells]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    detail = []
    for n in demos:
        for v in variants:
            row = [v, *([str(n)] if several else [])]
            for c in cells:
                rs = sorted(
                    (r for r in records if (r["variant"], r["cell"], r["demos"]) == (v, c, n)),
                    key=lambda r: r["seed"],
                )
                if not rs:
                    row.append("-")
                    continue
                rates = [r["rate"] for r in rs]
                std = statistics.stdev(rates) if len(rates) > 1 else 0.0
                seeds = " / ".join(_pct(x) for x in rates)
                row.append(f"**{_pct(statistics.fmean(rates))}** ± {_pct(std)} ({seeds})")
                intervals = "; ".join(
                    f"{r['successes']}/{r['n']} [{_pct(r['ci95'][0])}, {_pct(r['ci95'][1])}]" for r in rs
                )
                where = f"{v}{f', {n} demonstrations' if several else ''}, {c}"
                detail.append(f"- {where} (seeds {', '.join(str(r['seed']) for r in rs)}): {intervals}")
            lines.append("| " + " | ".join(row) + " |")
    seeds_note = "Success %, **mean** ± std over training seeds (each seed); each seed's 95% Wilson interval:"
    command = payload.get("command") or f"seq2seq-exp run <spec of {payload['name']}>"
    return "\n".join([*lines, "", seeds_note, "", *detail, "", f"Generated from `{command}`."])


def markers(name: str) -> tuple[str, str]:
    return f"<!-- seq2seq-exp: {name} -->", f"<!-- end seq2seq-exp: {name} -->"


def write_section(text: str, name: str, body: str) -> str:
    """`text` with the section `name` replaced by `body`; ReportError if its markers are missing."""
    start, end = markers(name)
    if start not in text or end not in text:
        raise ReportError(f"no section {name!r}: add the lines {start!r} and {end!r} where the table goes")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{body}\n{end}{tail}"


def sections(text: str) -> list[str]:
    """The names of the generated sections of `text`, in order."""
    prefix = "<!-- seq2seq-exp: "
    return [line[len(prefix) : -len(" -->")] for line in text.splitlines() if line.startswith(prefix)]


def stale_sections(doc: Path, records_dir: Path) -> list[str]:
    """The generated sections of `doc` that differ from what their records in `records_dir` give (or whose
    records are missing), each with the reason."""
    text = doc.read_text()
    problems = []
    for name in sections(text):
        path = records_dir / f"{name}.json"
        if not path.is_file():
            problems.append(f"{name}: no records at {path}")
            continue
        if write_section(text, name, table(load_records(path))) != text:
            problems.append(f"{name}: stale (run seq2seq-exp report <spec> --into {doc})")
    return problems
