"""Regenerate the table of contents of a Markdown document from its `##` / `###` headings.

    python tools/docs_contents.py docs/results.md           # rewrite the contents in place
    python tools/docs_contents.py --check docs/results.md   # exit 1 if they are stale

The contents sit between the markers `<!-- contents: generated from the headings -->` and
`<!-- end of contents -->`; the headings listed are those after the end marker (GitHub's anchor rules: lower
case, punctuation dropped, spaces to hyphens)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

START = "<!-- contents: generated from the headings -->"
END = "<!-- end of contents -->"


def anchor(title: str) -> str:
    """GitHub's anchor of a heading: lower case, markup and punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*]", "", title.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def contents(body: str) -> list[str]:
    """The contents lines of the `##` and `###` headings of `body` (fenced code skipped)."""
    lines: list[str] = []
    seen: dict[str, int] = {}
    fenced = False
    for line in body.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if fenced:
            continue
        m = re.match(r"^(##|###) (.+)$", line)
        if m:
            indent = "" if m.group(1) == "##" else "  "
            title = m.group(2).strip()
            shown = title.replace("`", "")
            slug = anchor(title)
            n = seen.get(slug, 0)  # GitHub numbers repeated anchors: slug, slug-1, slug-2, ...
            seen[slug] = n + 1
            lines.append(f"{indent}- [{shown}](#{slug if n == 0 else f'{slug}-{n}'})")
    return lines


def regenerate(text: str) -> str:
    """`text` with the block between the markers rebuilt; ValueError if the markers are missing."""
    if START not in text or END not in text:
        raise ValueError(f"expected the markers {START!r} and {END!r}; add them where the contents go")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    block = "\n".join(["## Contents", "", *contents(tail), ""])
    return f"{head}{START}\n{block}{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="the Markdown file")
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if the contents are stale, write nothing"
    )
    args = parser.parse_args(argv)
    text = args.path.read_text()
    new = regenerate(text)
    if args.check:
        if new != text:
            print(f"{args.path}: the contents are stale; run python tools/docs_contents.py {args.path}")
            return 1
        return 0
    args.path.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
