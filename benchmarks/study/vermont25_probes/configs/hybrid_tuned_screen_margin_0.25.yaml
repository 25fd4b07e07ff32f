# Probe: hybrid_tuned's building agents (tracking weight 1/3) with a 0.25 K comfort margin at both edges, scored every 5 episodes,
# seed 0, 15 vermont25 episodes. "screen" is no shipped budget: a probe script registered
# Budget(name="screen", train_steps=10800) in coordbench.budgets.BUDGETS and called
# coordbench.runner.run on this config in that process (code 4aa1d62; written with a docs-only edit in the tree).
# Record: benchmarks/study/vermont25_probes/hybrid_tuned_screen_margin_0.25/seed_0/
controller: hybrid_tuned
district: vermont25
seed: 0
budget: screen
reference: constant_mean
options: {"building_options": {"share_networks": true, "comfort_credit": "own", "tracking_credit": "difference", "noise_hold_h": [24], "reference_spread": 1.5, "auto_alpha": true, "alpha_per_dim": true, "target_entropy": [-1.0], "keep_best": true, "w_track": 0.3333333333333333, "eval_every": 5, "comfort_margin_k": 0.25}}
backend: fast
