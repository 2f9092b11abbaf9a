"""The paper's claims (``study/data/claims.yaml``, beside its numbers), decided on one value per method.

``claim_rows(env, reward, forgetting, cost)`` gives, for each of the env's claims, (its sentence,
whether every test of it holds, the numbers the tests read). The tests are a small vocabulary
(the file's header lists them); each names the methods it reads, so the numbers shown are those
it compared and a method without a value yet shows up in them."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import yaml

from study.paper import DISPLAY

CLAIMS_FILE = Path(__file__).with_name("data") / "claims.yaml"


@lru_cache(maxsize=None)
def _spec() -> dict:
    return yaml.safe_load(CLAIMS_FILE.read_text())


def _methods(names, groups: dict) -> list[str]:
    out: list[str] = []
    for name in names if isinstance(names, list) else [names]:
        out += groups.get(name, [name])
    return out


def _show(values: dict, methods) -> str:
    return ", ".join(f"{DISPLAY[m]} {values[m]:.3g}" for m in methods)


def _test(test: dict, values: dict, label: str, groups: dict) -> tuple[bool, str]:
    """One test on {method: value}: (holds, the numbers it read, with what they are)."""
    ranked = sorted(values, key=values.get)  # lowest first
    descending = sorted(values, key=values.get, reverse=True)  # ties keep their order either way
    if "highest" in test or "lowest" in test:
        high = "highest" in test
        method = test["highest" if high else "lowest"]
        if "among" in test:
            among = _methods(test["among"], groups)
            pick = (max if high else min)(values[m] for m in among)
            return values[method] == pick, f"{label}: {_show(values, among)}"
        order = descending if high else ranked
        shown = order[:3] + ([method] if method not in order[:3] else [])
        return (values[method] == (max if high else min)(values.values()),
                f"{label} rank {order.index(method) + 1} of {len(values)}: {_show(values, shown)}")
    if "rank" in test:
        rank = ranked.index(test["rank"]) + 1
        return rank <= test["at_most"], f"{label} rank {rank} of {len(values)}: {_show(values, ranked[:3])}"
    if "below" in test or "above" in test:
        side = "below" if "below" in test else "above"
        these, those = _methods(test[side], groups), _methods(test["all_of"], groups)
        holds = (all(values[m] < min(values[o] for o in those) for m in these) if side == "below"
                 else min(values[m] for m in these) > max(values[o] for o in those))
        return holds, f"{label}: {_show(values, these + [o for o in those if o not in these])}"
    if "under" in test:
        others = [m for m in values if m not in _methods(test["all_but"], groups)]
        return all(values[m] < test["under"] for m in others), f"{label}: {_show(values, others)}"
    if "top" in test:
        these = _methods(test["top"], groups)
        return (set(descending[:len(these)]) == set(these),
                f"{label}: {_show(values, descending[:len(these) + 1])}")
    if "within" in test:
        a, b = test["between"]
        return abs(values[a] - values[b]) <= test["within"], f"{label}: {_show(values, [a, b])}"
    if "under_share" in test:
        these, of = _methods(test["methods"], groups), test["of"]
        return (all(values[m] < values[of] * test["under_share"] for m in these),
                f"{label}: {_show(values, [of] + these)}")
    raise ValueError(f"{CLAIMS_FILE.name}: unknown test {test}")


def claim_rows(env: str, reward: dict, forgetting: dict, cost: dict) -> list[tuple[str, bool, str]]:
    spec = _spec()
    groups = spec["groups"]
    values = {"reward": reward, "forgetting": forgetting, "cost": cost}
    labels = {"reward": "success" if env == "continual_world" else "reward",
              "forgetting": "normalized forgetting", "cost": "cost"}
    rows = []
    for entry in spec[env]:
        results = [_test(t, values[t["value"]], labels[t["value"]], groups) for t in entry["tests"]]
        rows.append((entry["claim"], all(ok for ok, _ in results), "; ".join(why for _, why in results)))
    return rows


def envs() -> list[str]:
    return [key for key in _spec() if key != "groups"]
