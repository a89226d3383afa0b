"""A declarative experiment: task x variants x training seeds x demonstration counts x evaluation cells,
read from a TOML file (experiments/specs/*.toml) and checked as a whole before anything runs.

    name = "snap_on_levers"              # the records file: <out>/<name>.records.json
    task = "snap_on"
    out = "outputs/exp/snap_on"          # relative to the working directory
    variants = ["Seq2Seq", "Seq2Seq (0.4.0 defaults; dropout 0.3)"]   # lerobot_seq2seq.variants
    seeds = 3                            # training seeds 1000, 1001, ... (variants.TRAIN_SEEDS)
    demos = [50]                         # expert demonstrations (recording seeds 0..n-1), one dataset each
    data_randomize = "off"               # record the demonstrations under this randomization
    steps = 1500                         # lerobot-train steps (a variant's own `steps` wins)
    eval_episodes = 200                  # held-out episodes per evaluation

    [[cells]]                            # how each checkpoint is evaluated; default: one "clean" cell
    name = "zero wrench"
    zero_wrench = true                   # or randomize = "noise", policy_set = ["KEY=VALUE", ...]
    dir = "touch/{variant}/zero_wrench/seed{seed}"   # where its eval_info.json goes, relative to the root

The layout is the one experiments/table.py and demos_vs_success.py use, so that their cached runs are found:
with one demonstration count the root is `out`, with several it is `out/n<N>` for each (the data always
under `out/data/<task>_n<N>`); a checkpoint is `<root>/runs/<folder>/seed<S>`, a clean evaluation
`<root>/evals/<folder>/seed<S>`, another cell's `<root>/evals/<folder>/seed<S>/<cell>` unless `dir` says.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from sim_envs.randomization import parse as parse_randomization
from sim_envs.tasks.registry import task_names

from ..variants import TRAIN_SEEDS, VARIANTS

RANDOMIZE_HELP = "'off', 'realistic' or factors of sim_envs.randomization joined by ','"


class SpecError(ValueError):
    """An experiment spec that cannot run; the message lists every problem at once."""


@dataclass(frozen=True)
class Cell:
    """One evaluation condition of every checkpoint."""

    name: str = "clean"
    randomize: str = "off"
    zero_wrench: bool = False
    policy_set: tuple[str, ...] = ()  # seq2seq-eval --policy-set KEY=VALUE overrides
    dir: str = ""  # relative to the root, with {variant} (the run folder) and {seed}; "" = the default

    @property
    def slug(self) -> str:
        return self.name.replace(" ", "_")

    def folder(self, variant_folder: str, seed: int) -> Path:
        """Where this cell's evaluation of `variant_folder`'s seed `seed` goes, relative to the root."""
        if self.dir:
            return Path(self.dir.format(variant=variant_folder, seed=seed))
        base = Path("evals") / variant_folder / f"seed{seed}"
        return base if self.name == "clean" else base / self.slug

    def eval_options(self) -> dict[str, Any]:
        """seq2seq-eval's EvalConfig fields this cell sets, but for `policy_set` (parsed by the runner)."""
        opts: dict[str, Any] = {}
        if self.randomize != "off":
            opts["randomize"] = self.randomize
        if self.zero_wrench:
            opts["zero_wrench"] = True
        return opts


@dataclass(frozen=True)
class Spec:
    """A whole experiment (see the module docstring for the file format)."""

    name: str
    task: str
    out: Path
    variants: tuple[str, ...]
    seeds: int = 3
    demos: tuple[int, ...] = (50,)
    data_randomize: str = "off"
    steps: int = 1500
    eval_episodes: int = 200
    cells: tuple[Cell, ...] = field(default_factory=lambda: (Cell(),))

    def root(self, demos: int) -> Path:
        """The folder of the runs and evaluations trained on `demos` demonstrations."""
        return self.out if len(self.demos) == 1 else self.out / f"n{demos}"

    @property
    def train_seeds(self) -> tuple[int, ...]:
        return TRAIN_SEEDS[: self.seeds]

    @property
    def records_path(self) -> Path:
        return self.out / f"{self.name}.records.json"


KEYS = {f.name for f in fields(Spec)}  # the keys a spec file may hold: its fields
CELL_KEYS = {f.name for f in fields(Cell)}


def _check_randomize(value: Any, where: str, problems: list[str]) -> None:
    try:
        parse_randomization(str(value))
    except ValueError as err:
        problems.append(f"{where} = {value!r}: expected {RANDOMIZE_HELP} ({err})")


def parse_spec(raw: dict[str, Any], source: str = "<spec>") -> Spec:
    """A Spec from the TOML table `raw`; SpecError naming every problem (unknown keys, variants, tasks...)."""
    problems: list[str] = []
    for key in sorted(set(raw) - KEYS):
        problems.append(f"unknown key {key!r} (expected some of {sorted(KEYS)})")
    for key in ("name", "task", "out", "variants"):
        if key not in raw:
            problems.append(f"missing key {key!r}")
    task = raw.get("task")
    if task is not None and task not in task_names():
        problems.append(f"task = {task!r}: expected one of {task_names()}")
    variants = raw.get("variants", [])
    if not isinstance(variants, list) or not variants:
        problems.append(f"variants = {variants!r}: expected a non-empty list of names")
        variants = []
    for v in variants:
        if v not in VARIANTS:
            problems.append(f"variant {v!r} is not in lerobot_seq2seq.variants (e.g. {sorted(VARIANTS)[:3]})")
    seeds = raw.get("seeds", 3)
    if not isinstance(seeds, int) or not 1 <= seeds <= len(TRAIN_SEEDS):
        problems.append(f"seeds = {seeds!r}: expected an integer in [1, {len(TRAIN_SEEDS)}]")
    demos = raw.get("demos", [50])
    demos = [demos] if isinstance(demos, int) else demos
    if not isinstance(demos, list) or not demos or not all(isinstance(n, int) and n > 0 for n in demos):
        problems.append(f"demos = {raw.get('demos')!r}: expected a positive integer or a list of them")
        demos = [50]
    for key in ("steps", "eval_episodes"):
        value = raw.get(key, 1)
        if not isinstance(value, int) or value <= 0:
            problems.append(f"{key} = {value!r}: expected a positive integer")
    _check_randomize(raw.get("data_randomize", "off"), "data_randomize", problems)
    cells = []
    for i, c in enumerate(raw.get("cells", [{}])):
        where = f"cells[{i}]"
        if not isinstance(c, dict):
            problems.append(f"{where}: expected a table ([[cells]])")
            continue
        for key in sorted(set(c) - CELL_KEYS):
            problems.append(f"{where}: unknown key {key!r} (expected some of {sorted(CELL_KEYS)})")
        _check_randomize(c.get("randomize", "off"), f"{where}.randomize", problems)
        policy_set = c.get("policy_set", [])
        if not isinstance(policy_set, list) or not all(isinstance(s, str) and "=" in s for s in policy_set):
            problems.append(f"{where}.policy_set = {policy_set!r}: expected a list of 'KEY=VALUE' strings")
            policy_set = []
        cells.append(
            Cell(
                name=str(c.get("name", "clean")),
                randomize=str(c.get("randomize", "off")),
                zero_wrench=bool(c.get("zero_wrench", False)),
                policy_set=tuple(policy_set),
                dir=str(c.get("dir", "")),
            )
        )
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        problems.append(f"cells: names must be distinct, got {names}")
    if problems:
        raise SpecError(f"{source}: {len(problems)} problem(s):\n" + "\n".join(f"  - {p}" for p in problems))
    return Spec(
        name=str(raw["name"]),
        task=str(task),
        out=Path(str(raw["out"])),
        variants=tuple(variants),
        seeds=int(seeds),
        demos=tuple(demos),
        data_randomize=str(raw.get("data_randomize", "off")),
        steps=int(raw.get("steps", 1500)),
        eval_episodes=int(raw.get("eval_episodes", 200)),
        cells=tuple(cells),
    )


def load_spec(path: str | Path) -> Spec:
    """The Spec of the TOML file `path` (SpecError if it is missing, not TOML, or does not check)."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"{path}: no such spec file (see experiments/specs/ for examples)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"{path}: not valid TOML: {err}") from err
    return parse_spec(raw, str(path))
