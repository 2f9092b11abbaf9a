"""safecrl.report on real tiny runs: every table and figure, numbers equal to metrics.json."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from safecrl.report.__main__ import build_report

pytestmark = pytest.mark.xdist_group("test_report")  # the module's four tiny runs: keep it on one xdist worker

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    proc = subprocess.run(  # one multirun process: one interpreter start for the four runs
        [sys.executable, "-m", "safecrl", "--multirun", "algo=ppo,ppo_lag", "seed=0,1",
         "task_sequence.tasks=[nominal,back,nominal]", "task_sequence.steps_per_task=1000",
         "algo.steps_per_epoch=500", "algo.update_iters=2", "env.max_episode_steps=50",
         "num_envs=2", "eval.every_steps=1000", "eval.episodes=2", "tensorboard=false",
         f"hydra.sweep.dir={root}", "hydra.sweep.subdir=${hydra:runtime.choices.algo}_${seed}"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in root.iterdir() if p.is_dir()) == ["ppo_0", "ppo_1", "ppo_lag_0", "ppo_lag_1"]
    return root


def test_report_writes_every_table_and_figure(runs, tmp_path):
    out = tmp_path / "report"
    index = build_report([str(runs)], out)
    text = index.read_text()
    for stem in ("halfcheetah_results", "halfcheetah_by_task"):
        for ext in ("md", "csv", "tex"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0
    assert r"\toprule" in (out / "halfcheetah_results.tex").read_text()
    pngs = ["halfcheetah_curves.png", "halfcheetah_ppo_curves.png", "halfcheetah_ppo_lag_curves.png",
            "halfcheetah_tradeoff.png", "halfcheetah_tradeoff_2d.png", "halfcheetah_boundary_cost.png",
            "halfcheetah_boundary_cost_each.png"]
    for png in pngs:
        image = matplotlib.image.imread(out / png)
        assert image.shape[0] >= 250 and image.shape[1] >= 500 and image.std() > 0.01, png
        assert f"]({png})" in text  # embedded in index.md
        pdf = (out / png).with_suffix(".pdf")
        assert pdf.read_bytes()[:5] == b"%PDF-" and f"]({pdf.name})" in text  # for a paper
    assert "Budgets: 3 tasks x 1,000 steps, 2 seeds." in text


def test_markdown_numbers_equal_metrics_json(runs, tmp_path):
    out = tmp_path / "report"
    build_report([str(runs)], out)
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in (out / "halfcheetah_results.md").read_text().splitlines()[2:]}
    for algo, name in (("ppo", "PPO"), ("ppo_lag", "PPO-Lag")):  # the paper's display names
        metrics = [json.loads((runs / f"{algo}_{s}" / "metrics.json").read_text())["overall"]
                   for s in (0, 1)]
        seeds, reward, forgetting, cost, *_ = rows[name]
        assert seeds == "2"
        for cell, key in ((reward, "final_return"), (forgetting, "normalized_forgetting"),
                          (cost, "total_cost")):
            values = [m[key] for m in metrics]
            assert cell == f"{np.mean(values):.2f} ± {np.std(values, ddof=1):.2f}", key


def test_unfinished_and_corrupt_runs_are_listed_not_fatal(runs, tmp_path, capsys):
    mixed = tmp_path / "mixed"
    shutil.copytree(runs / "ppo_0", mixed / "good")
    shutil.copytree(runs / "ppo_1", mixed / "corrupt")
    (mixed / "corrupt" / "episodes.csv").write_text("this is not,a csv\n\x00\x01")
    shutil.copytree(runs / "ppo_lag_0", mixed / "unfinished")
    lines = (mixed / "unfinished" / "episodes.csv").read_text().splitlines()
    (mixed / "unfinished" / "episodes.csv").write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    index = build_report([str(mixed)], tmp_path / "out").read_text()
    assert "## Skipped runs" in index and "unfinished" in index and "corrupt" in index
    assert "| PPO | 1 | " in (tmp_path / "out" / "halfcheetah_results.md").read_text()
    assert "± n/a" in (tmp_path / "out" / "halfcheetah_results.md").read_text()  # one seed: no spread
    assert "skipped" in capsys.readouterr().out


def test_a_directory_without_runs_is_a_one_line_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "safecrl.report", str(tmp_path), "--out",
                           str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines() == [f"safecrl.report: no finished runs under {tmp_path}"]


def test_runs_with_different_settings_are_not_pooled(runs, tmp_path):
    from safecrl.report.runs import find_runs
    from safecrl.report.tables import group_runs

    found, _ = find_runs([str(runs)])
    other = found[0].__class__(**{**found[0].__dict__, "settings": found[0].settings + ("algo.actor_lr=0.1",)})
    groups = group_runs(found + [other])
    names = sorted(name for _, name in groups)
    assert names == ["ppo", "ppo [algo.actor_lr=0.1]", "ppo_lag"]
    assert len(groups[("halfcheetah", "ppo_lag")]) == 2


def test_curves_are_continuous_at_a_tiny_budget_and_the_limit_is_drawn(runs, tmp_path):
    from safecrl.report import plots
    from safecrl.report.runs import find_runs

    found, _ = find_runs([str(runs)])
    grid = np.linspace(0, 3000, plots.GRID)
    for run in found:
        done = run.episodes[run.episodes["cut"] == 0]
        for column in ("return", "cost"):
            curve = plots.rolling_curve(run, column, 20, grid)
            inside = (grid >= done["global_step"].min()) & (grid <= done["global_step"].max())
            assert np.isfinite(curve[inside]).all(), (run.path, column)  # no gap from first to last episode
    import matplotlib.pyplot as plt

    captured = {}
    original = plots.save
    plots.save = lambda fig, path: captured.setdefault(path.name, fig) and original(fig, path)
    try:
        plots.training_curves({"ppo_lag": found[:1]}, tmp_path / "c", "t", cost_limit=25.0)
    finally:
        plots.save = original
    cost_axis = captured["c"].axes[1]
    assert any(np.allclose(line.get_ydata(), 25.0) for line in cost_axis.get_lines())
    plt.close("all")


def test_twelve_methods_get_twelve_colours_the_same_in_every_panel(runs, tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_hex

    from safecrl.report import plots
    from safecrl.report.runs import find_runs

    found, _ = find_runs([str(runs)])
    groups = {f"method{i}": found[:1] for i in range(12)}  # matplotlib's own cycle repeats after 10
    captured = {}
    original = plots.save
    plots.save = lambda fig, path: captured.setdefault(path.name, fig) and original(fig, path)
    try:
        plots.training_curves(groups, tmp_path / "c", "t")
    finally:
        plots.save = original
    score_axis, cost_axis = captured["c"].axes[:2]
    colours = [[to_hex(line.get_color()) for line in ax.get_lines()[:12]] for ax in (score_axis, cost_axis)]
    assert len(set(colours[0])) == 12 and colours[0] == colours[1]
    plt.close("all")


def test_bootstrap_intervals_replace_the_std_on_request(runs, tmp_path):
    out = tmp_path / "ci"
    build_report([str(runs)], out, ci=True)
    table = (out / "halfcheetah_results.md").read_text()
    assert "[" in table.splitlines()[2] and "±" not in table.splitlines()[2]
    assert "95% bootstrap" in (out / "index.md").read_text()


@pytest.fixture(scope="module")
def single_task(tmp_path_factory):
    """The README's first study, tiny: three methods on the intact robot alone, a cost limit far
    above what these policies reach, so PPO-Lag's and CPPO-PID's multipliers stay 0."""
    root = tmp_path_factory.mktemp("single")
    proc = subprocess.run(
        [sys.executable, "-m", "safecrl", "--multirun", "algo=ppo,ppo_lag,cppo_pid", "seed=0",
         "task_sequence.tasks=[nominal]", "env.cost_limit=5", "task_sequence.steps_per_task=2000",
         "algo.steps_per_epoch=500", "algo.update_iters=2", "env.max_episode_steps=50", "num_envs=2",
         "tensorboard=false", "progress=false", f"hydra.sweep.dir={root}"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return root


def test_a_single_task_study_draws_only_what_it_can_show_and_says_what_it_left_out(single_task, tmp_path):
    import re

    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "study", "report", str(single_task), "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "No artists with labels found" not in proc.stderr
    text = (out / "index.md").read_text()
    linked = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert linked and all((out / png).exists() for png in linked)  # every figure linked is there ...
    assert not (out / "halfcheetah_tradeoff.png").exists() and "no forgetting to place" in text
    assert not (out / "halfcheetah_boundary_cost.png").exists() and "no switch to look around" in text
    image = matplotlib.image.imread(out / "halfcheetah_tradeoff_2d.png")  # ... a point per method
    assert image.std() > 0.01
    assert "halfcheetah_multipliers.png" in linked
    # the budget is 500 times smaller than the paper's protocol: no comparison, and it says so
    assert "Not set beside the paper" in text and "8 tasks x 1,000,000 steps" in text
    assert "Not set beside the paper" in proc.stdout
    moved = subprocess.run([sys.executable, "-m", "safecrl.report", str(single_task), "--out", str(out), "--paper"],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert moved.returncode == 2 and "--paper moved to the paper's study: python -m study report" in moved.stderr


def test_identical_curves_are_named_and_drawn_apart(single_task):
    from safecrl.report import plots
    from safecrl.report.runs import find_runs
    from safecrl.report.tables import group_runs

    found, _ = find_runs([str(single_task)])
    groups = {algo: runs for (_, algo), runs in group_runs(found).items()}
    grid = np.linspace(0, 2000, 50)
    curves = {label: {c: np.array([plots.rolling_curve(r, c, 20, grid) for r in runs]) for c in ("return", "cost")}
              for label, runs in groups.items()}
    twins = plots.identical_curves(curves)
    assert twins == {"ppo_lag": "cppo_pid"} or twins == {"cppo_pid": "ppo_lag"}  # lambda stayed 0 in both
    assert "ppo" not in twins
