"""seq2seq-exp (lerobot_seq2seq/exp): specs checked as a whole, a run over cached steps trains nothing and
writes its records, the report's tables and the document sections they are kept in."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lerobot_seq2seq.exp import report as rep
from lerobot_seq2seq.exp.runner import jobs_of, launch_submitit, run
from lerobot_seq2seq.exp.spec import SpecError, load_spec, parse_spec
from lerobot_seq2seq.scripts import exp as cli
from lerobot_seq2seq.scripts.stats import SuccessRate
from lerobot_seq2seq.variants import VARIANTS

REPO = Path(__file__).resolve().parents[2]
SPECS = sorted((REPO / "experiments" / "specs").glob("*.toml"))


def minimal(**over: object) -> dict[str, object]:
    return {"name": "t", "task": "snap_on", "out": "o", "variants": ["Seq2Seq"], **over}


def test_the_shipped_specs_parse() -> None:
    assert SPECS, "experiments/specs/ has no spec"
    for path in SPECS:
        spec = load_spec(path)
        assert spec.variants and all(v in VARIANTS for v in spec.variants), path


def test_every_problem_of_a_spec_is_named_at_once() -> None:
    raw = minimal(
        task="door",
        variants=["Seq2Seq", "Mine"],
        seeds=7,
        colour="red",
        data_randomize="windy",
        cells=[{"name": "a", "zero_wrench": True, "size": 1}, {"name": "a", "policy_set": ["x"]}],
    )
    with pytest.raises(SpecError) as err:
        parse_spec(raw, "bad.toml")
    text = str(err.value)
    named = ("task = 'door'", "'Mine'", "seeds = 7", "'colour'", "data_randomize", "'size'", "KEY=VALUE")
    for expected in named:
        assert expected in text, (expected, text)
    assert "names must be distinct" in text
    assert text.startswith("bad.toml: 8 problem(s)")


def test_layout_follows_table_and_demos_sweep(tmp_path: Path) -> None:
    one = parse_spec(minimal(out=str(tmp_path), demos=50))
    many = parse_spec(minimal(out=str(tmp_path), demos=[10, 200], cells=[{}, {"name": "zero wrench"}]))
    assert one.root(50) == tmp_path
    assert many.root(10) == tmp_path / "n10"
    job = jobs_of(many)[0]
    assert job.checkpoint_dir == tmp_path / "n10" / "runs" / "seq2seq_v040" / "seed1000"
    assert job.eval_dirs() == {
        "clean": tmp_path / "n10" / "evals" / "seq2seq_v040" / "seed1000",
        "zero wrench": tmp_path / "n10" / "evals" / "seq2seq_v040" / "seed1000" / "zero_wrench",
    }


def fake_cache(root: Path, folder: str, seeds: dict[int, int], cell_dir: str = "") -> None:
    """A finished experiment on disk: the dataset's info, each seed's checkpoint and its evaluation."""
    (root / "data" / "snap_on_n50" / "meta").mkdir(parents=True, exist_ok=True)
    (root / "data" / "snap_on_n50" / "meta" / "info.json").write_text("{}")
    for seed, successes in seeds.items():
        ckpt = root / "runs" / folder / f"seed{seed}" / "checkpoints" / "last" / "pretrained_model"
        ckpt.mkdir(parents=True, exist_ok=True)
        (ckpt / "model.safetensors").write_bytes(b"")
        out = root / "evals" / folder / f"seed{seed}" / cell_dir
        out.mkdir(parents=True, exist_ok=True)
        summary = {"successes": successes, "n_episodes": 200}
        (out / "eval_info.json").write_text(json.dumps({"summary": {**summary, "summary": "s"}}))


def test_a_run_over_cached_steps_trains_nothing_and_writes_records(tmp_path: Path) -> None:
    fake_cache(tmp_path, "seq2seq_v040", {1000: 177, 1001: 163, 1002: 174})
    spec = parse_spec(minimal(name="tab", out=str(tmp_path)))
    assert all(job.done() for job in jobs_of(spec))
    path = run(spec, command="seq2seq-exp run tab.toml", log=lambda _: None)
    payload = rep.load_records(path)
    assert [r["successes"] for r in payload["records"]] == [177, 163, 174]
    assert payload["records"][0]["ci95"] == pytest.approx(
        [SuccessRate.of(177, 200).low, SuccessRate.of(177, 200).high]
    )
    text = rep.table(payload)
    assert "| Seq2Seq | **85.7** ± 3.7 (88.5 / 81.5 / 87.0) |" in text
    assert "177/200 [83.3, 92.2]" in text
    assert "Generated from `seq2seq-exp run tab.toml`." in text


def test_sections_are_written_and_staleness_is_found(tmp_path: Path) -> None:
    fake_cache(tmp_path, "seq2seq_v040", {1000: 100})
    spec = parse_spec(minimal(name="tab", out=str(tmp_path), seeds=1))
    payload = rep.load_records(run(spec, log=lambda _: None))
    start, end = rep.markers("tab")
    doc = tmp_path / "doc.md"
    doc.write_text(f"# Results\nprose\n{start}\nold\n{end}\nmore prose\n")
    records_dir = tmp_path / "records"
    records_dir.mkdir()
    (records_dir / "tab.json").write_text(json.dumps(payload))
    stale = rep.stale_sections(doc, records_dir)
    assert stale == [f"tab: stale (run seq2seq-exp report <spec> --into {doc})"]
    doc.write_text(rep.write_section(doc.read_text(), "tab", rep.table(payload)))
    assert rep.stale_sections(doc, records_dir) == []
    text = doc.read_text()
    assert text.startswith("# Results\nprose\n") and text.endswith(f"{end}\nmore prose\n")
    with pytest.raises(rep.ReportError, match="add the lines"):
        rep.write_section("no markers", "tab", "x")


def test_the_results_documents_generated_sections_are_fresh() -> None:
    problems = rep.stale_sections(REPO / "docs" / "results.md", REPO / rep.RECORDS_DIR)
    assert problems == [], problems


def test_cli_reports_a_bad_spec_without_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ntask = "snap_on"\n')
    assert cli.main(["run", str(bad), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "missing key 'out'" in err and "missing key 'variants'" in err
    assert cli.main(["report", str(tmp_path / "none.toml")]) == 2
    assert "no such spec file" in capsys.readouterr().err


@pytest.mark.slow  # submitit's local executor starts a worker process per job
def test_the_submitit_launcher_runs_jobs_in_local_processes(tmp_path: Path) -> None:
    pytest.importorskip("submitit")
    fake_cache(tmp_path, "seq2seq_v040", {1000: 120, 1001: 130})
    spec = parse_spec(minimal(name="tab", out=str(tmp_path), seeds=2))
    jobs = jobs_of(spec)
    # the jobs cross to worker processes and their records come back, the same as run in this process
    got = launch_submitit(jobs, tmp_path / "submitit", "local", timeout_min=5)
    assert got == [job() for job in jobs]
    assert [r[0]["successes"] for r in got] == [120, 130]
    assert list((tmp_path / "submitit").glob("*_submitted.pkl")), "submitit kept no job files"
