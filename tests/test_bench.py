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
