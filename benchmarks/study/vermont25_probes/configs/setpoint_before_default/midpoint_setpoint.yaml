# Probe: the setpoint meaning's yardstick (every setpoint at the band's middle, batteries idle), when
# it was midpoint_setpoint: today's midpoint (rerun today with --controller midpoint).
# Record: benchmarks/study/vermont25_probes/setpoint_before_default/midpoint_setpoint/seed_N/ (code dcee6ec).
# Seeds 0, 1, 2 ran: this file is seed 0; --seed N reruns seed N.
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/setpoint_before_default/midpoint_setpoint.yaml --out DIR
controller: midpoint_setpoint
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
