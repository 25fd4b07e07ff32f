# Probe: the same with the actors' initial Gaussian std at 0.3 instead of 0.1: does wider
# exploration reach house B11?
# heating_curve was the learners' default hvac action then: rerun as it ran with --option hvac_action='"heating_curve"'
# Record: benchmarks/study/vermont25_probes/mappo_own_comfort_b720_mb64_s03/ (code 1aa9c3f).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/mappo_own_comfort_b720_mb64_s03.yaml --out DIR
controller: mappo_own_comfort
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {batch_steps: 720, minibatch_steps: 64, update_threads: 1, init_scale: 0.3}
backend: fast
