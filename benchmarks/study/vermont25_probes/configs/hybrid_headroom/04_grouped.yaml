# Probe: one row of `python benchmarks/hybrid_headroom.py --district vermont25 --out
# benchmarks/study/vermont25_probes/hybrid_headroom` (the battery MPC beside constant setpoints,
# against the MPC; that command runs every row and writes headroom.md); this file reruns the row alone.
# Record: benchmarks/study/vermont25_probes/hybrid_headroom/04_grouped/ (code 807cbf3).
# Rerun: coordbench run --config benchmarks/study/vermont25_probes/configs/hybrid_headroom/04_grouped.yaml --out DIR
controller: grouped
district: vermont25
seed: 0
budget: quick
reference: constant_mean
options:
  building: midpoint
  building_options: {x: 0.0}
backend: fast
