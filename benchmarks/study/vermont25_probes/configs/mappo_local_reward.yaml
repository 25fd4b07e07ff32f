# Probe: mappo_local_reward (own comfort plus the house's share of r_k): given their own house's
# credit, do MAPPO's agents trade comfort for tracking?
# Record: benchmarks/study/vermont25_probes/mappo_local_reward/ (code a8c8841).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_local_reward.yaml --out DIR
controller: mappo_local_reward
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
