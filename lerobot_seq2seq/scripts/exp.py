"""seq2seq-exp: run a declarative experiment (experiments/specs/*.toml) and report its tables.

seq2seq-exp run experiments/specs/snap_on_levers.toml             # resumable; cached steps are skipped
seq2seq-exp run SPEC --dry-run                                    # the jobs, and which are done
seq2seq-exp run SPEC --launcher submitit                          # a SLURM job array (local without SLURM)
seq2seq-exp report SPEC                                           # print the tables
seq2seq-exp report SPEC --into docs/results.md                    # rewrite its marked section there
seq2seq-exp check docs/results.md                                 # fail if a generated section is stale
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from dataset_tools.optional import MissingExtraError

from ..exp.report import RECORDS_DIR, ReportError, load_records, stale_sections, table, write_section
from .help_format import DefaultsHelpFormatter


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="seq2seq-exp", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    fmt = DefaultsHelpFormatter
    run = sub.add_parser("run", help="train and evaluate every job of a spec", formatter_class=fmt)
    run.add_argument("spec", type=Path, help="the experiment's TOML spec")
    run.add_argument("--launcher", choices=("local", "submitit"), default="local", help="where the jobs run")
    run.add_argument("--jobs", type=int, default=1, help="local worker processes (1: in this process)")
    run.add_argument(
        "--cluster",
        default=None,
        help="submitit's cluster: none = SLURM if present, else local; 'local', 'debug'",
    )
    run.add_argument("--dry-run", action="store_true", help="list the jobs and which are done; run nothing")
    report = sub.add_parser("report", help="the tables of a spec's records", formatter_class=fmt)
    report.add_argument("spec", type=Path, help="the experiment's TOML spec")
    report.add_argument(
        "--records", type=Path, default=None, help="records file (default: <out>/<name>.records.json)"
    )
    report.add_argument(
        "--into",
        type=Path,
        default=None,
        help=f"rewrite the spec's marked section of this document and publish its records to {RECORDS_DIR}/",
    )
    check = sub.add_parser("check", help="fail if a generated section is stale", formatter_class=fmt)
    check.add_argument("doc", type=Path, help="the document, e.g. docs/results.md")
    check.add_argument("--records-dir", type=Path, default=RECORDS_DIR, help="the published records")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # the spec reads the variant registry, which reads the policy configs (LeRobot): after parsing
    from ..exp.spec import SpecError, load_spec

    try:
        if args.command == "check":
            problems = stale_sections(args.doc, args.records_dir)
            for p in problems:
                print(p, file=sys.stderr)
            return 1 if problems else 0
        spec = load_spec(args.spec)
        if args.command == "run":
            if args.jobs < 1:
                raise SpecError(f"--jobs {args.jobs}: expected at least 1")
            # the runner imports the training and evaluation stack (torch, LeRobot): after parsing
            from ..exp.runner import jobs_of, run

            if args.dry_run:
                for job in jobs_of(spec):
                    state = "done" if job.done() else "to run"
                    print(
                        f"{state:7s} {job.variant} (seed {job.seed}, {job.demos} demonstrations) {job.root}"
                    )
                return 0
            run(spec, launcher=args.launcher, workers=args.jobs, command=f"seq2seq-exp run {args.spec}",
                cluster=args.cluster)  # fmt: skip
            return 0
        records_path = args.records or spec.records_path
        if args.records is None and not records_path.is_file():  # a fresh clone: the published records
            records_path = RECORDS_DIR / f"{spec.name}.json"
        payload = load_records(records_path)
        body = table(payload)
        if args.into is None:
            print(body)
            return 0
        args.into.write_text(write_section(args.into.read_text(), spec.name, body))
        published = RECORDS_DIR / f"{spec.name}.json"
        published.parent.mkdir(parents=True, exist_ok=True)
        if records_path.resolve() != published.resolve():
            shutil.copyfile(records_path, published)
        print(f"wrote the section {spec.name!r} of {args.into}; records in {published}")
        return 0
    except (SpecError, ReportError, MissingExtraError) as err:
        print(f"seq2seq-exp: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
