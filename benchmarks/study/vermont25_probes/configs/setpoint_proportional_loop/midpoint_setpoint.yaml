# Probe: the yardstick midpoint_setpoint with the setpoint meaning's first, proportional loop, replaced
# by the integrating loop: it reruns as it ran only at its code version.
# Record: benchmarks/study/vermont25_probes/setpoint_proportional_loop/midpoint_setpoint/seed_N/ (code ab48e61).
# Seeds 0, 1, 2 ran: this file is seed 0; --seed N reruns seed N.
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/setpoint_proportional_loop/midpoint_setpoint.yaml --out DIR
controller: midpoint_setpoint
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
