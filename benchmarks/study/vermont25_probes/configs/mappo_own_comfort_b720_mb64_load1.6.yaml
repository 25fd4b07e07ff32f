# Probe: the same with the design loads varied by episode (load_spread 1.6, as
# mappo_randomised_load, per-house actors).
# heating_curve was the learners' default hvac action then: rerun as it ran with --option hvac_action='"heating_curve"'
# Record: benchmarks/study/vermont25_probes/mappo_own_comfort_b720_mb64_load1.6/ (code ca63f1e).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_own_comfort_b720_mb64_load1.6.yaml --out DIR
controller: mappo_own_comfort
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {batch_steps: 720, minibatch_steps: 64, update_threads: 1, load_spread: 1.6}
backend: fast
