# Probe: the battery MPC beside every house held at 22 degC (x = 0.5), the band's middle.
# midpoint_setpoint is today's midpoint: rerun today with --option building='"midpoint"'.
# Record: benchmarks/study/vermont25_probes/battery_mpc_with_setpoint_x0.5/ (code dcee6ec).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/battery_mpc_with_setpoint_x0.5.yaml --out DIR
controller: grouped
district: vermont25
seed: 0
budget: full
reference: constant_mean
options:
  building: midpoint_setpoint
  building_options: {x: 0.5}
backend: fast
