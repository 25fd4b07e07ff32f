# Probe: MAPPO at 4x the protocol's tracking weight (w_track 1/3 instead of 1/12): asked for
# tracking, does it trade comfort for it?
# Record: benchmarks/study/vermont25_probes/mappo_w_track_x4/ (code d6fe13a).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_w_track_x4.yaml --out DIR
controller: mappo
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {w_track: 0.3333333333333333}
backend: fast
