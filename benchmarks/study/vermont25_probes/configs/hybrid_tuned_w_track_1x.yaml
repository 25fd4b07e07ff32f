# Probe: the tuned hybrid with its building agents' tracking credit at the protocol's weight (1/12)
# and scored every 10 episodes: hybrid_tuned as it was at code 8bcf723, 3 seeds trained together.
# Record: benchmarks/study/vermont25_probes/hybrid_tuned_w_track_1x/seed_{0,1,2}/
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/hybrid_tuned_w_track_1x.yaml --option 'building_options={"share_networks": true, "comfort_credit": "own", "tracking_credit": "difference", "noise_hold_h": [24], "reference_spread": 1.5, "auto_alpha": true, "alpha_per_dim": true, "target_entropy": [-1.0], "keep_best": true}' --out DIR
controller: hybrid_tuned
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
