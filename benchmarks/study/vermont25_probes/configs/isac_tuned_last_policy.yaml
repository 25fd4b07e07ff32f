# Probe: the tuned I-SAC's last policy at the full budget (no keep_best), 3 seeds.
# isac_tuned had no keep_best at code 53cab30, which ran it (seeds 0-2 together); today the same
# run is `--option keep_best=false` on top of this file.
# Record: benchmarks/study/vermont25_probes/isac_tuned_last_policy/seed_{0,1,2}/
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/isac_tuned_last_policy.yaml --option keep_best=false --out DIR
controller: isac_tuned
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
