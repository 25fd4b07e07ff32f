# Probe: the same with r_k scaled in training by a factor per day in [1/1.5, 1.5], so that the
# policy reads the reference and lowers February's setpoints.
# Record: benchmarks/study/vermont25_probes/mappo_local_reward_day_noise_s05_entropy_0.01_refspread_1.5/seed_N/ (code 46450de).
# Seeds 0, 1, 2 ran: this file is seed 0; --seed N reruns seed N.
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_local_reward_day_noise_s05_entropy_0.01_refspread_1.5.yaml --out DIR
controller: mappo_local_reward
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {noise_hold_h: 24, init_scale: 0.5, entropy_coeff: 0.01, reference_spread: 1.5}
backend: fast
