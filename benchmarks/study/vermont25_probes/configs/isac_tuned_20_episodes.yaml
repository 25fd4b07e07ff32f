# Probe: the tuned I-SAC (code 53cab30, no keep_best) after 20 vermont25 episodes, scored every 5.
# "screen" is no shipped budget: the probe registered Budget(name="screen", train_steps=14_400)
# in coordbench.budgets.BUDGETS and called coordbench.runner.run on this config in that process.
# Record: benchmarks/study/vermont25_probes/isac_tuned_20_episodes/seed_0/
controller: isac_tuned
district: vermont25
seed: 0
budget: screen
reference: constant_mean
options: {eval_every: 5}
backend: fast
