# Probe: MAPPO in the setpoint meaning of the hvac action (integrating loop), when that was the
# variant mappo_setpoint, before it became the learners' default: today's mappo is its config
# (rerun today with --controller mappo).
# Record: benchmarks/study/vermont25_probes/setpoint_before_default/mappo_setpoint/seed_N/ (code dcee6ec).
# Seeds 0, 1, 2 ran: this file is seed 0; --seed N reruns seed N.
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/setpoint_before_default/mappo_setpoint.yaml --out DIR
controller: mappo_setpoint
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {}
backend: fast
