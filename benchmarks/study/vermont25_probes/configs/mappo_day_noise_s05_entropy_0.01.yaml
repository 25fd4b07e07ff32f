# Probe: day-held exploration at 5x the starting width (init_scale 0.5) with an entropy
# bonus, under the shared reward.
# Record: benchmarks/study/vermont25_probes/mappo_day_noise_s05_entropy_0.01/ (code ec9ab8a).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_day_noise_s05_entropy_0.01.yaml --out DIR
controller: mappo_day_noise
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {init_scale: 0.5, entropy_coeff: 0.01}
backend: fast
