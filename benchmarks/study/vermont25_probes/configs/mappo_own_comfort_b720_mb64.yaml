# Probe: mappo_own_comfort with an update after every episode on 64-hour minibatches: do more
# updates reach house B11 with the agent's own comfort term?
# heating_curve was the learners' default hvac action then: rerun as it ran with --option hvac_action='"heating_curve"'
# Record: benchmarks/study/vermont25_probes/mappo_own_comfort_b720_mb64/ (code ca63f1e).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_own_comfort_b720_mb64.yaml --out DIR
controller: mappo_own_comfort
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {batch_steps: 720, minibatch_steps: 64, update_threads: 1}
backend: fast
