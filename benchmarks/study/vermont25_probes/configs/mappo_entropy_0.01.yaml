# Probe: MAPPO with an entropy bonus of 0.01: does keeping the actors' std at its start move it?
# Record: benchmarks/study/vermont25_probes/mappo_entropy_0.01/ (code ec9ab8a).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_entropy_0.01.yaml --out DIR
controller: mappo
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {entropy_coeff: 0.01}
backend: fast
