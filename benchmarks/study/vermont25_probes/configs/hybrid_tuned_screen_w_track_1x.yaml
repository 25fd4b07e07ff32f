# Probe: hybrid_tuned's building agents screened at tracking weight 1/12 (the protocol's), scored every 5 episodes,
# seed 0, 10 vermont25 episodes. "screen" is no shipped budget: a probe script registered
# Budget(name="screen", train_steps=7200) in coordbench.budgets.BUDGETS and called
# coordbench.runner.run on this config in that process (code c5a6f7f).
# Record: benchmarks/study/vermont25_probes/hybrid_tuned_screen_w_track_1x/seed_0/
controller: hybrid_tuned
district: vermont25
seed: 0
budget: screen
reference: constant_mean
options: {"building_options": {"share_networks": true, "comfort_credit": "own", "tracking_credit": "difference", "noise_hold_h": [24], "reference_spread": 1.5, "auto_alpha": true, "alpha_per_dim": true, "target_entropy": [-1.0], "keep_best": true, "eval_every": 5}}
backend: fast
