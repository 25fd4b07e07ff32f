# Probe: hybrid_tuned (4x tracking credit) with its critics' target update rate tau 1e-3 (5e-3 as registered), seed 0, 20 vermont25 episodes.
# "screen" is no shipped budget: a probe script registered Budget(name="screen", train_steps=14400)
# in coordbench.budgets.BUDGETS and called coordbench.runner.run on this config in that process (code df36027).
# Record: benchmarks/study/vermont25_probes/hybrid_tuned_screen_tau_1e-3/seed_0/
controller: hybrid_tuned
district: vermont25
seed: 0
budget: screen
reference: constant_mean
options: {"building_options": {"share_networks": true, "comfort_credit": "own", "tracking_credit": "difference", "noise_hold_h": [24], "reference_spread": 1.5, "auto_alpha": true, "alpha_per_dim": true, "target_entropy": [-1.0], "keep_best": true, "w_track": 0.3333333333333333, "eval_every": 5, "tau": 0.001}}
backend: fast
