# Probe: I-SAC with the protocol's reward in the setpoint meaning of the hvac action (integrating loop),
# before that meaning became the learners' default (today's isac has it without the option).
# Record: benchmarks/study/vermont25_probes/isac_setpoint/ (code dcee6ec).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/isac_setpoint.yaml --out DIR
controller: isac
district: vermont25
seed: 0
budget: full
reference: constant_mean
options: {hvac_action: setpoint}
backend: fast
