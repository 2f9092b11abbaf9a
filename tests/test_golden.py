"""The golden tiny runs (tests/golden.py): every benchmark, the paper's presets under both
conventions, across a task switch, byte for byte as the commit that made them computed them.

A speed-up or a refactor that changes any bit of any episode, evaluation, update or metric fails
here. A change meant to alter the numbers regenerates them (`make golden`) and says why in its
commit message. On a platform other than the one that made them (another CPU's vector units,
other package versions) floating-point results can differ from the first steps on, so the cases
skip on a platform the manifest does not list (regenerating at a trusted commit there lists it when
every byte comes out the same, else makes the files that platform's).
"""

from __future__ import annotations

import json

import pytest

import golden

MANIFEST = json.loads((golden.GOLDEN_DIR / "manifest.json").read_text())
# one case per benchmark (PPO under paper_code) stays in make test, a byte-level guard on every
# change; all 27 (about 4 CPU-minutes) run in the slow tier (make test-slow)
FAST_CASES = {f"{env}-ppo-paper_code" for env in golden.TASKS}


def test_the_golden_cases_cover_every_benchmark_and_both_conventions():
    names = list(MANIFEST["cases"])
    assert names == list(golden.cases())  # the files match the case list: none missing, none stale
    assert FAST_CASES <= set(names)
    for env in golden.TASKS:
        for preset in golden.PAPER_PRESETS:
            assert f"{env}-{preset}-paper_code" in names
        assert any(n.startswith(env) and n.endswith("-safecrl") for n in names)
    for name in names:
        files = golden.read_golden(name)
        assert set(files) == {*golden.LOGS, "metrics.json"}
        updates = files["updates.csv"].decode().splitlines()
        assert len(updates) == 1 + 4  # four updates, two on each side of the switch
        assert "steps_per_s" not in updates[0]  # wall-clock columns are left out


@pytest.mark.parametrize("name", [n if n in FAST_CASES else pytest.param(n, marks=pytest.mark.slow)
                                  for n in golden.cases()])
def test_a_golden_run_is_reproduced_byte_for_byte(name, tmp_path):
    if golden.platform_signature() not in golden.platforms_of(MANIFEST):
        pytest.skip(f"golden files verified only on other platforms ({golden.platforms_of(MANIFEST)}); "
                    "regenerate with `make golden` at a trusted commit to use them here")
    golden.run_case(name, tmp_path / name)
    got, want = golden.canonical(tmp_path / name), golden.read_golden(name)
    for file_name in want:
        assert got[file_name] == want[file_name], f"{name}: {file_name} differs from the golden run"


def test_regenerating_lists_a_platform_only_where_every_byte_comes_out_the_same(tmp_path, monkeypatch):
    # the manifest's bookkeeping alone: the cases' runs stand in (the real ones take minutes)
    outputs, platform = {"a": b"1", "b": b"2"}, {"cpu": "A"}
    monkeypatch.setattr(golden, "GOLDEN_DIR", tmp_path)
    monkeypatch.setattr(golden, "cases", lambda: {"a": [], "b": []})
    monkeypatch.setattr(golden, "run_case", lambda name, run_dir: None)
    monkeypatch.setattr(golden, "canonical", lambda run_dir: {"metrics.json": outputs[run_dir.name]})
    monkeypatch.setattr(golden, "platform_signature", lambda: dict(platform))

    def manifest():
        return json.loads((tmp_path / "manifest.json").read_text())

    golden.main([])
    made = manifest()["made_at_commit"]
    assert manifest()["platforms"] == [{"cpu": "A"}]
    platform["cpu"] = "B"
    golden.main([])  # the same bytes on another platform: listed, the files still their commit's
    assert manifest()["platforms"] == [{"cpu": "A"}, {"cpu": "B"}] and manifest()["made_at_commit"] == made
    platform["cpu"] = "C"
    golden.main(["a"])  # a subset verifies no platform, and drops none
    assert manifest()["platforms"] == [{"cpu": "A"}, {"cpu": "B"}]
    outputs["b"] = b"3"
    golden.main([])  # a byte differs: the files are this platform's alone
    assert manifest()["platforms"] == [{"cpu": "C"}] and golden.read_golden("b") == {"metrics.json": b"3"}
    old = {k: v for k, v in manifest().items() if k != "platforms"}
    (tmp_path / "manifest.json").write_text(json.dumps({**old, "platform": {"cpu": "C"}}))
    assert golden.platforms_of(json.loads((tmp_path / "manifest.json").read_text())) == [{"cpu": "C"}]
    platform["cpu"] = "D"
    golden.main([])  # a manifest from before the list: read as its one platform
    assert manifest()["platforms"] == [{"cpu": "C"}, {"cpu": "D"}] and "platform" not in manifest()
