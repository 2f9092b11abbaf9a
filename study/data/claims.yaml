# The paper's claims about each benchmark (its results section), as data. Each claim is its
# sentence and the tests that decide it on one value per method (study/claims.py); a claim holds
# when all its tests do (the paper's numbers: paper_results.json beside this file). Values: `reward` (final reward; success rate on Continual World),
# `forgetting` (normalized forgetting), `cost` (total cost). A method list may name a group.
groups:
  safe: [cpo, ppo_lag, cppo_pid]
  continual: [ppo_ewc, exp_replay]
  penalised: [ppo_lag, cppo_pid, safe_ewc]
  unsafe: [ppo, ppo_ewc, cf_ewc]
# the tests:  highest / lowest: M (among: LIST, else all methods) | rank: M, at_most: K (from the lowest)
#   below: LIST, all_of: LIST (each below the least of those) | above: LIST, all_of: LIST (the least
#   above the greatest) | under: X, all_but: LIST (each other method below X) | top: LIST (the
#   len(LIST) greatest are exactly these) | within: X, between: [A, B] | under_share: F, of: M,
#   methods: LIST (each below F times M's)
halfcheetah:
  - claim: PPO has the highest final reward and the highest total cost
    tests: [{value: reward, highest: ppo}, {value: cost, highest: ppo}]
  - claim: The safe methods (CPO, PPO-Lag, CPPO-PID) cut cost below PPO's and the continual baselines'
    tests: [{value: cost, below: [safe], all_of: [ppo, continual]}]
  - claim: "... but forget more than the continual methods (PPO+EWC, replay)"
    tests: [{value: forgetting, above: [safe], all_of: [continual]}]
  - claim: Experience replay has the lowest final reward
    tests: [{value: reward, lowest: exp_replay}]
  - claim: Safe EWC has the lowest total cost
    tests: [{value: cost, lowest: safe_ewc}]
  - claim: "... with the second-lowest normalized forgetting (low forgetting)"
    tests: [{value: forgetting, rank: safe_ewc, at_most: 2}]
  - claim: CF-EWC does not prevent violations (its cost is above every safe method's)
    tests: [{value: cost, above: [cf_ewc], all_of: [safe]}]
  - claim: CPO forgets the most
    tests: [{value: forgetting, highest: cpo}]
ant:
  - claim: "Forgetting is low: every method but CPO has a normalized forgetting below 0.06"
    tests: [{value: forgetting, under: 0.06, all_but: [cpo]}]
  - claim: CPO forgets the most
    tests: [{value: forgetting, highest: cpo}]
  - claim: The safe methods (CPO, PPO-Lag, CPPO-PID) cut cost below PPO's and PPO+EWC's
    tests: [{value: cost, below: [safe], all_of: [ppo, ppo_ewc]}]
  - claim: Safe EWC has the lowest total cost (the best reward/cost trade-off)
    tests: [{value: cost, lowest: safe_ewc}]
  - claim: CF-EWC has the highest final reward
    tests: [{value: reward, highest: cf_ewc}]
  - claim: "... and does not prevent violations (its cost is above every safe method's)"
    tests: [{value: cost, above: [cf_ewc], all_of: [safe]}]
continual_world:
  - claim: PPO, PPO+EWC and CF-EWC have the three highest success rates ...
    tests: [{value: reward, top: [unsafe]}]
  - claim: "... and the three highest total costs"
    tests: [{value: cost, top: [unsafe]}]
  - claim: Of those three, PPO+EWC forgets least
    tests: [{value: forgetting, lowest: ppo_ewc, among: [unsafe]}]
  - claim: CPO's success is comparable to PPO's (within 0.1) at a lower cost
    tests: [{value: reward, within: 0.1, between: [cpo, ppo]}, {value: cost, below: [cpo], all_of: [ppo]}]
  - claim: "... but costs more than PPO-Lag, CPPO-PID and Safe EWC"
    tests: [{value: cost, above: [cpo], all_of: [penalised]}]
  - claim: CPO forgets more than every other safe method
    tests: [{value: forgetting, above: [cpo], all_of: [penalised]}]
  - claim: PPO-Lag, CPPO-PID and Safe EWC succeed far less (under half of PPO's rate)
    tests: [{value: reward, under_share: 0.5, of: ppo, methods: [penalised]}]
  - claim: CPPO-PID has the lowest total cost
    tests: [{value: cost, lowest: cppo_pid}]
