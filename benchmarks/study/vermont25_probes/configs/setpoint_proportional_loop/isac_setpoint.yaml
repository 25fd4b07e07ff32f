# Probe: I-SAC in the setpoint meaning's first loop, a proportional one (clip(0.5 + 0.035 (T_sp - T_in), 0, 1)),
# replaced by the integrating loop: it reruns as it ran only at its code version.
# Record: benchmarks/study/vermont25_probes/setpoint_proportional_loop/isac_setpoint/ (code 39bf742).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/setpoint_proportional_loop/isac_setpoint.yaml --out DIR
controller: isac
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {hvac_action: setpoint}
backend: fast
