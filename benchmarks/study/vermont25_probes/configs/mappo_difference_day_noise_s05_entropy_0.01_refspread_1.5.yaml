# Probe: mappo_tuned's candidate with one hold for both action dimensions (the setpoint's and the battery's draws held a day).
# Record: benchmarks/study/vermont25_probes/mappo_difference_day_noise_s05_entropy_0.01_refspread_1.5/seed_0/ (code 934c13a).
# Seed 0 ran (seed 1 was stopped halfway for the 3-seed candidates of benchmarks/study/vermont25_full).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_difference_day_noise_s05_entropy_0.01_refspread_1.5.yaml --out DIR
controller: mappo
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {comfort_credit: own, tracking_credit: difference, noise_hold_h: 24, init_scale: 0.5, entropy_coeff: 0.01, reference_spread: 1.5}
backend: fast
