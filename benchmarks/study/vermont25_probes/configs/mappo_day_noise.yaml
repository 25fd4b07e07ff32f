# Probe: mappo_day_noise (each actor's exploration draw held for a day): does exploring a day
# at a time move MAPPO's setpoints?
# Record: benchmarks/study/vermont25_probes/mappo_day_noise/ (code ec9ab8a).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_day_noise.yaml --out DIR
controller: mappo_day_noise
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
