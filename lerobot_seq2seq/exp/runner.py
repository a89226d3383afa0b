"""Run an experiment spec: record its datasets, then one job per (variant, training seed, demonstration count)
that trains the checkpoint and evaluates it in every cell, each step skipped when its output exists
(resumable and idempotent: a second run on a finished experiment trains and evaluates nothing). The jobs are
independent; they run in this process (`jobs=1`), in local worker processes, or on a cluster through
submitit (SLURM; its local executor runs them as local processes). The results are gathered into one
records file, `<out>/<name>.records.json`, from which `seq2seq-exp report` writes the tables.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from dataset_tools.optional import import_optional

from ..harness.rollout import parse_overrides
from ..variants import VARIANTS
from . import runs
from .spec import Spec

LAUNCHERS = ("local", "submitit")
RECORDS_VERSION = 1


@dataclass(frozen=True)
class Job:
    """One training run and its evaluations (picklable: it crosses to worker processes and cluster nodes)."""

    spec: Spec
    variant: str
    seed: int
    demos: int

    @property
    def folder(self) -> str:
        return VARIANTS[self.variant].folder

    @property
    def root(self) -> Path:
        return self.spec.root(self.demos)

    @property
    def checkpoint_dir(self) -> Path:
        return self.root / "runs" / self.folder / f"seed{self.seed}"

    def eval_dirs(self) -> dict[str, Path]:
        return {c.name: self.root / c.folder(self.folder, self.seed) for c in self.spec.cells}

    def done(self) -> bool:
        """Whether every evaluation of this job is on disk (so running it does nothing)."""
        return all((d / "eval_info.json").is_file() for d in self.eval_dirs().values())

    def __call__(self) -> list[dict[str, Any]]:
        """Train (once) and evaluate (once per cell); the records of this job's evaluations."""
        spec = self.spec
        variant = VARIANTS[self.variant]
        data = runs.dataset(spec.task, self.demos, spec.out, randomize=spec.data_randomize)
        ckpt = runs.trained(spec.task, variant, self.seed, data, self.root, spec.steps)
        records = []
        for cell in spec.cells:
            opts = cell.eval_options()
            if cell.policy_set:
                opts["policy_overrides"] = parse_overrides(cell.policy_set)
            out_dir = self.root / cell.folder(self.folder, self.seed)
            result = runs.evaluated(ckpt, spec.task, out_dir, spec.eval_episodes, **opts)
            rate = runs.rate_of(result)
            records.append(
                {
                    "variant": self.variant,
                    "folder": self.folder,
                    "seed": self.seed,
                    "demos": self.demos,
                    "cell": cell.name,
                    "successes": rate.successes,
                    "n": rate.n,
                    "rate": rate.rate,
                    "ci95": [rate.low, rate.high],
                    "checkpoint": str(ckpt),
                    "eval_dir": str(out_dir),
                }
            )
        return records


def jobs_of(spec: Spec) -> list[Job]:
    """Every job of `spec`, in the order of its demonstration counts, variants and seeds."""
    return [Job(spec, v, s, n) for n in spec.demos for v in spec.variants for s in spec.train_seeds]


def _call(job: Job) -> list[dict[str, Any]]:
    return job()


def launch_local(jobs: Sequence[Job], workers: int) -> list[list[dict[str, Any]]]:
    """The jobs in this process (`workers` 1) or in `workers` local processes."""
    if workers <= 1:
        return [job() for job in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_call, jobs))


def launch_submitit(jobs: Sequence[Job], folder: Path, cluster: str | None, **params: Any) -> list[Any]:
    """The jobs as a submitit job array (`cluster` None: SLURM where there is one, else local processes;
    "local" or "debug" to force submitit's own executors); waits for every result."""
    submitit = import_optional("submitit", "seq2seq-exp run --launcher submitit")
    executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
    if params:
        executor.update_parameters(**params)
    submitted = executor.map_array(_call, list(jobs))
    return [j.result() for j in submitted]


def write_records(spec: Spec, records: list[dict[str, Any]], command: str) -> Path:
    """Write the experiment's records file (atomically) and return its path."""
    order = {n: i for i, n in enumerate(spec.variants)}
    cells = {c.name: i for i, c in enumerate(spec.cells)}
    records = sorted(records, key=lambda r: (r["demos"], order[r["variant"]], r["seed"], cells[r["cell"]]))
    payload = {
        "version": RECORDS_VERSION,
        "name": spec.name,
        "task": spec.task,
        "command": command,
        "spec": {**asdict(spec), "out": str(spec.out)},
        "records": records,
    }
    path = spec.records_path
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1, default=str) + "\n")
    tmp.replace(path)
    return path


def run(
    spec: Spec,
    *,
    launcher: str = "local",
    workers: int = 1,
    command: str = "",
    cluster: str | None = None,
    submitit_params: dict[str, Any] | None = None,
    log: Callable[[str], None] = runs.log,
) -> Path:
    """Run every job of `spec` (cached ones cost nothing) and write its records; the records file's path."""
    if launcher not in LAUNCHERS:
        raise ValueError(f"launcher {launcher!r}: expected one of {LAUNCHERS}")
    t0 = time.perf_counter()
    for n in spec.demos:  # recorded here, once, before any job reads them
        runs.dataset(spec.task, n, spec.out, randomize=spec.data_randomize)
    jobs = jobs_of(spec)
    todo = [j for j in jobs if not j.done()]
    done = len(jobs) - len(todo)
    log(f"{spec.name}: {len(jobs)} jobs, {done} already done, {len(todo)} to run ({launcher})")
    if launcher == "submitit" and todo:
        launch_submitit(todo, spec.out / "submitit", cluster, **(submitit_params or {}))
    elif todo:
        launch_local(todo, workers)
    records = [r for job_records in launch_local(jobs, 1) for r in job_records]  # all cached by now
    path = write_records(spec, records, command)
    log(f"{spec.name}: wrote {path} ({len(records)} evaluations, {time.perf_counter() - t0:.0f} s)")
    return path
