# Probe: MAPPO with an update after every episode on minibatches of 64 hours (100 updates, about
# 12,000 gradient steps, against 50): do more updates reach house B11?
# heating_curve was the learners' default hvac action then: rerun as it ran with --option hvac_action='"heating_curve"'
# Record: benchmarks/study/vermont25_probes/mappo_b720_mb64/ (code ca63f1e).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_b720_mb64.yaml --out DIR
controller: mappo
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {batch_steps: 720, minibatch_steps: 64, update_threads: 1}
backend: fast
