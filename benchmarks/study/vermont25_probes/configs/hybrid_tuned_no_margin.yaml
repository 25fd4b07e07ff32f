# Probe: the tuned hybrid without a comfort margin (its building agents' tracking credit at 4x,
# scored every 5 episodes): hybrid_tuned as it was at code e6c8d61, 3 seeds trained together.
# Record: benchmarks/study/vermont25_probes/hybrid_tuned_no_margin/seed_{0,1,2}/
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/hybrid_tuned_no_margin.yaml --option 'building_options={"share_networks": true, "comfort_credit": "own", "tracking_credit": "difference", "noise_hold_h": [24], "reference_spread": 1.5, "auto_alpha": true, "alpha_per_dim": true, "target_entropy": [-1.0], "keep_best": true, "w_track": 0.3333333333333333, "eval_every": 5}' --out DIR
controller: hybrid_tuned
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
