"""The benchmark's report arithmetic (the benchmark itself runs outside the test suite)."""

from safecrl.bench import markdown


def test_ratios_to_sb3_and_to_ppo():
    rows = [
        {"env": "halfcheetah", "preset": "sb3_ppo", "steps_per_s": 500.0, "peak_rss_mb": 400.0},
        {"env": "halfcheetah", "preset": "ppo", "steps_per_s": 2000.0, "peak_rss_mb": 450.0,
         "share": {"a": 0.1, "b": 0.2, "c": 0.6, "d": 0.1}},
        {"env": "halfcheetah", "preset": "ppo_lag", "steps_per_s": 1800.0, "peak_rss_mb": 460.0,
         "share": {"a": 0.1, "b": 0.2, "c": 0.6, "d": 0.1}},
    ]
    lines = markdown(rows).splitlines()
    assert "| halfcheetah | ppo | 2,000 | 4.00 | +0% | 450 | 10% | 20% | 60% | 10% |" in lines
    assert "| halfcheetah | ppo_lag | 1,800 | 3.60 | -10% |" in lines[4]


def test_the_phase_clock_counts_nested_time_once(monkeypatch):
    from safecrl import protocol_bench
    from safecrl.protocol_bench import PhaseClock

    now = [0.0]  # a clock the test moves: no sleeping, no load-dependent timing
    monkeypatch.setattr(protocol_bench.time, "perf_counter", lambda: now[0])
    clock = PhaseClock()
    with clock.phase("update"):
        now[0] += 2.0
        with clock.phase("mechanisms"):
            now[0] += 3.0
        now[0] += 1.0
    assert clock.seconds["update"] == 3.0  # its own 3 s, not the nested 3 s as well
    assert clock.seconds["mechanisms"] == 3.0

    class Env:
        def step(self):
            now[0] += 0.5

    env = Env()
    clock.wrap(env, "step", "env code")
    env.step(), env.step()
    assert clock.seconds["env code"] == 1.0 and clock.calls == {"step": 2}  # timed and counted per call


def test_the_protocol_benchmark_times_a_runs_first_steps_phase_by_phase(tmp_path):
    """`python -m safecrl.bench protocol` as a user runs it: the study's overrides, the first
    epochs, every phase and the simulator floor in protocol.json."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    study = tmp_path / "tiny.yaml"
    study.write_text("name: tiny\ncommon: [env=ant, progress=false, tensorboard=false]\n"
                     "sets:\n  P: {seeds: [0], overrides: [conventions=paper_code, num_envs=1]}\n")
    proc = subprocess.run([sys.executable, "-m", "safecrl.bench", "protocol", "--study", f"{study}:P",
                           "algo=ppo_ewc", "algo.steps_per_epoch=1000", "algo.update_iters=2",
                           "task_sequence.steps_per_task=1500", "eval.every_steps=1000", "eval.episodes=1",
                           "env.max_episode_steps=100", "--steps", "2000", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300, cwd=Path(__file__).parent.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    [result] = json.loads((tmp_path / "out/protocol.json").read_text())
    assert result["steps"] == 2500  # 1,000 + 500 (the task's end) + 1,000: the epoch that crossed 2,000 ends
    assert result["overrides"][:3] == ["env=ant", "progress=false", "tensorboard=false"]
    phases = result["phases_s"]
    assert abs(sum(phases.values()) - result["wall_s"]) < 0.05 * result["wall_s"]  # exclusive: they add up
    for phase in ("simulator", "env code", "policy inference", "update", "evaluation", "checkpoints",
                  "task switches", "mechanisms"):  # the run crossed a task end: EWC's Fisher, an evaluation
        assert phases[phase] > 0, phase
    assert result["floor"]["steps"] == 2500 and result["floor"]["simulator_s"] < result["floor"]["env_step_s"]
    assert result["wall_over_simulator_floor"] > 1
    assert result["wall_over_simulator_in_run"] == result["wall_s"] / phases["simulator"] > 1
    assert result["projection"]["total_steps"] == 8 * 1500 and result["projection"]["task_switches"] == 8
    assert result["one_task_switch_s"] > 0  # the first task's start, two crossings: paid per switch, not per step
    assert len(result["update_passes"]) == 3 and all(1 <= n <= 2 for n in result["update_passes"])
    assert result["update_ms_per_pass"] == 1e3 * phases["update"] / sum(result["update_passes"])
    assert "env-steps/s" in proc.stdout and "| simulator |" in proc.stdout and "ms per pass" in proc.stdout
    assert f"wall / the simulator's own time in the run {result['wall_over_simulator_in_run']:.2f}" in proc.stdout

    bad = subprocess.run([sys.executable, "-m", "safecrl.bench", "protocol", "--study", f"{study}:Q"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "no set 'Q'" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_the_protocol_clock_times_the_hooks_a_mechanism_defines_and_not_the_bases_defaults():
    from safecrl.continual.cf_ewc import CostFisherEWC
    from safecrl.continual.ewc import EWC
    from safecrl.protocol_bench import defines
    from safecrl.safety.none import NoSafety

    assert defines(EWC(), "actor_penalty_gradient") and defines(EWC(), "on_task_end")
    assert defines(CostFisherEWC(), "on_task_end")  # inherited from EWC: still the mechanism's own work
    # the base's no-op defaults, called several times a minibatch: left to the update's phase
    assert not defines(EWC(), "surrogate_samples") and not defines(NoSafety(), "actor_penalty_gradient")
    assert not defines(NoSafety(), "no_such_hook")


def test_a_profiles_summary_counts_each_sample_once_per_function(tmp_path):
    """py-spy's raw stacks -> self and inclusive shares per function, a function's lines added
    up, a recursive function counted once per sample; the command prints both tables."""
    import subprocess
    import sys

    from safecrl.profile_summary import frame_name, summarize

    raw = ("<module> (/work/x/safecrl/runner.py:10);step (/v/lib/python3.11/site-packages/mujoco/env.py:5) 6\n"
           "<module> (/work/x/safecrl/runner.py:10);step (/v/lib/python3.11/site-packages/mujoco/env.py:7) 2\n"
           "<module> (/work/x/safecrl/runner.py:12);f (/work/x/safecrl/algos/ppo.py:3);f (/work/x/safecrl/algos/ppo.py:4) 2\n"
           "\nnot a stack line\n")
    assert frame_name("c10::function_ref<void (char**, long const*, long, long)>::callback_fn<" + "x" * 80
                      + "> (libtorch_cpu.so)") == "c10::function_ref<...> (libtorch_cpu.so)"
    summary = summarize(raw)
    assert summary["samples"] == 10
    assert summary["self"] == [("step (mujoco/env.py)", 0.8), ("f (safecrl/algos/ppo.py)", 0.2)]
    # <module> is on every sample: an entry point, left out of the inclusive table
    assert dict(summary["inclusive"]) == {"step (mujoco/env.py)": 0.8, "f (safecrl/algos/ppo.py)": 0.2}
    path = tmp_path / "raw.txt"
    path.write_text(raw)
    out = subprocess.run([sys.executable, "-m", "safecrl.bench", "profile", str(path), "--top", "1"],
                         capture_output=True, text=True, check=True).stdout
    assert out.count("| 80.0% | `step (mujoco/env.py)` |") == 2 and "<module>" not in out  # self and inclusive
    bad = subprocess.run([sys.executable, "-m", "safecrl.bench", "profile", str(tmp_path / "none.txt")],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "no such file" in bad.stderr


def test_two_protocol_files_compare_run_by_run(tmp_path):
    import json
    import subprocess
    import sys

    def row(overrides, speed, ratio, minutes):
        return {"overrides": overrides, "env_steps_per_s": speed, "wall_over_simulator_floor": ratio,
                "projection": {"minutes": minutes}}

    before = [row(["env=ant", "algo=ppo"], 2000.0, 3.0, 66.0), row(["env=ant", "algo=cpo"], 1000.0, 5.0, 130.0),
              row(["env=ant", "algo=ppo"], 2500.0, 2.4, 53.0),  # measured twice: the last row counts
              {**row(["env=cw", "algo=ppo"], 1000.0, 4.0, 200.0), "update_passes": [2, 2], "update_ms_per_pass": 20.0,
              "simulator_in_run_us_per_step": 400.0}]  # an older row: the in-run ratio from this, 1000 / 400
    after = [row(["env=ant", "algo=ppo"], 3000.0, 2.0, 44.0), row(["env=hc", "algo=ppo"], 9000.0, 9.0, 15.0),
             {**row(["env=cw", "algo=ppo"], 900.0, 3.6, 220.0), "update_passes": [3, 4], "update_ms_per_pass": 12.34,
              "wall_over_simulator_in_run": 2.345}]
    (tmp_path / "a.json").write_text(json.dumps(before))
    (tmp_path / "b.json").write_text(json.dumps(after))
    out = subprocess.run([sys.executable, "-m", "safecrl.bench", "protocol", "--compare", str(tmp_path / "a.json"),
                          str(tmp_path / "b.json")], capture_output=True, text=True, check=True).stdout
    rows = [line for line in out.splitlines() if line.startswith("| env=")]
    assert rows == ["| env=ant algo=ppo | 2,500 | 3,000 | 1.20 | 2.40 | 2.00 | - | - | 53 | 44 | - | - | - | - |",  # in both
                    # slower per env step, faster per pass: its KL stop came later; the in-run ratio
                    # recorded, or from an older row's simulator time per step ("-" without either)
                    "| env=cw algo=ppo | 1,000 | 900 | 0.90 | 4.00 | 3.60 | 2.50 | 2.35 | 200 | 220 | 4 | 7 | 20.0 | 12.3 |"]
    none = subprocess.run([sys.executable, "-m", "safecrl.bench", "protocol", "--compare", str(tmp_path / "b.json"),
                           str(tmp_path / "b.json").replace("b.json", "c.json")], capture_output=True, text=True)
    assert none.returncode != 0 and "no such file" in none.stderr
