"""A wheel installed outside the repository finds its configs: it trains, sweeps and reports
from another directory (the configs travel inside the package as safecrl/_conf)."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# the module's one wheel: built on one xdist worker (two builds at once share the checkout's build/)
# the slow tier (make test-slow): it builds and installs the wheel
pytestmark = [pytest.mark.xdist_group("test_packaging"), pytest.mark.slow]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The wheel built from this checkout, installed into a folder of its own (its dependencies
    are this environment's), and a working directory far from the repository."""
    base = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                            "-w", str(base / "dist"), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next((base / "dist").glob("safecrl-*.whl"))
    install = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                              str(base / "site"), str(wheel)], capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr[-2000:]
    work = base / "elsewhere"
    work.mkdir()
    return wheel, base / "site", work


def run(site: Path, work: Path, *args, timeout=300):
    env = {**os.environ, "PYTHONPATH": str(site)}  # before this checkout's editable install
    return subprocess.run([sys.executable, *args], cwd=work, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_the_wheel_carries_the_configs_and_the_sweeps(installed):
    wheel, _, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert "safecrl/_conf/config.yaml" in names and "safecrl/_conf/algo/cf_ewc.yaml" in names
    assert "safecrl/_conf/sweep/ppo_halfcheetah.yaml" in names  # conf/sweep is a link to sweeps/: copied
    assert "safecrl/algos/fused_step.cpp" in names and "safecrl/envs/ant_step.c" in names  # built at first use
    assert not any(n.startswith("study/") or "released_curves" in n for n in names)  # the paper's study stays in the checkout


def test_an_installed_wheel_trains_sweeps_and_reports_from_another_directory(installed):
    _, site, work = installed
    where = run(site, work, "-c", "import safecrl, safecrl.paths as p; print(safecrl.__file__); print(p.CONFIG_DIR)")
    assert where.stdout.splitlines() == [str(site / "safecrl" / "__init__.py"), str(site / "safecrl" / "_conf")]
    tiny = ["task_sequence.steps_per_task=400", "algo.steps_per_epoch=200", "algo.update_iters=2", "num_envs=2",
            "env.max_episode_steps=50", "eval.episodes=2", "tensorboard=false", "progress=false"]
    train = run(site, work, "-m", "safecrl", "experiment=quickstart", *tiny, "hydra.run.dir=run")
    assert train.returncode == 0, train.stderr[-2000:]
    assert (work / "run" / "metrics.json").exists()
    sweep = run(site, work, "-m", "safecrl", "--multirun", "sweep=ppo_halfcheetah", "hydra.sweeper.n_trials=2",
                f"hydra.sweeper.storage=sqlite:///{work / 'study.db'}", *tiny, "algo.update_iters=int(interval(1,3))",
                "hydra.sweep.dir=sweep")
    assert sweep.returncode == 0, sweep.stderr[-2000:]
    report = run(site, work, "-m", "safecrl.report", "run", "sweep", "--out", "report")
    assert report.returncode == 0, report.stderr[-2000:]
    assert "3 runs" in (work / "report" / "index.md").read_text()
