"""The reproduction study's committed data and document agree: the document rebuilds from the
results to the same text, and every run's metrics.json is what its own episodes give."""

import shutil
from pathlib import Path

import pytest

from safecrl.metrics import main as metrics_main
from safecrl.report.reproduction import build

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "halfcheetah_paper"
RUNS = sorted(p.parent for p in RESULTS.glob("*/*/seed*/metrics.json"))


def test_the_document_is_what_its_data_says(tmp_path):
    rebuilt = build(RESULTS, ROOT / "study" / "halfcheetah_paper.md", tmp_path / "reproduction.md")
    assert rebuilt.read_text() == (ROOT / "docs" / "reproduction.md").read_text(), (
        "docs/reproduction.md drifts from results/: rebuild it with "
        "python -m safecrl.study doc halfcheetah_paper")


@pytest.mark.parametrize("run", RUNS, ids=[str(r.relative_to(RESULTS)) for r in RUNS])
def test_each_runs_metrics_are_recomputed_from_its_committed_episodes(run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    metrics_main([str(copy)])
    assert (copy / "metrics.json").read_text() == (run / "metrics.json").read_text()
