# Probe: held and wide exploration with the local reward: the first
# learner to find the trade the protocol's return asks for (January).
# Record: benchmarks/study/vermont25_probes/mappo_local_reward_day_noise_s05_entropy_0.01/seed_N/ (code 46450de, ec9ab8a).
# Seeds 0, 1, 2 ran: this file is seed 0; --seed N reruns seed N.
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_local_reward_day_noise_s05_entropy_0.01.yaml --out DIR
controller: mappo_local_reward
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {noise_hold_h: 24, init_scale: 0.5, entropy_coeff: 0.01}
backend: fast
