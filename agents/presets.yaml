# Presets: a registered base controller under a name of its own, with some of its options set.
#
#   name:
#     base: a registered base controller (not another preset)
#     options: {option: value, ...}   # checked as --option values are; --option overrides them
#     description: one line for `coordbench controllers`
#     in_leaderboard: false           # run by a leaderboard that names no controllers (default false)
#
# A preset inherits every capability flag of its base. Each variant below changes one thing of
# the SPEC's protocol and says so; none is in the default leaderboard (name it with
# --controllers). Users add their own with `--presets FILE` (the same format).

# I-SAC (agents/isac.py)
isac_auto_alpha:
  base: isac
  options: {auto_alpha: true}
  description: "I-SAC variant: entropy temperature auto-tuned (target entropy -|A| per agent) instead of fixed at 0.2."
isac_own_comfort:
  base: isac
  options: {comfort_credit: own}
  description: "I-SAC variant: per-agent reward, the shared tracking term plus the agent's own house's comfort term."
isac_local_reward:
  # One change from isac_own_comfort: the agent's house tracks its share of r_k (envs/reward.py).
  base: isac
  options: {comfort_credit: own, tracking_credit: own}
  description: "I-SAC variant: a local reward, own comfort plus the agent's house tracking its share of r_k."
isac_heating_curve:
  base: isac
  options: {hvac_action: heating_curve}
  description: "I-SAC variant: the hvac action is a multiple of each house's load curve instead of a setpoint."
isac_day_noise:
  # What a sampled action does to the house's load shows in the return only over hours.
  base: isac
  options: {noise_hold_h: 24}
  description: "I-SAC variant: each agent's exploration noise held for a day (24 h) instead of redrawn every hour."
isac_shared:
  # For large districts (issue 49): one actor and one pair of critics serve every house, each on
  # its own observation and its static sizes; an update's cost does not grow with the houses
  # (benchmarks/scaling.py). Not the SPEC's independent learners.
  base: isac
  options: {share_networks: true}
  description: "I-SAC variant: one network pair shared by every house (parameter sharing, house sizes as input)."

# MAPPO (agents/mappo.py)
mappo_own_comfort:
  base: mappo
  options: {comfort_credit: own}
  description: "MAPPO variant: per-agent reward (shared tracking plus the agent's own comfort), a value per agent from V(s)."
mappo_local_reward:
  base: mappo
  options: {comfort_credit: own, tracking_credit: own}
  description: "MAPPO variant: a local reward, own comfort plus the agent's house tracking its share of r_k."
mappo_day_noise:
  base: mappo
  options: {noise_hold_h: 24}
  description: "MAPPO variant: each actor's exploration noise held for a day (24 h) instead of redrawn every hour."
mappo_shared_actor:
  # The question it asks: a house whose response to heat changes between the periods (B11 of
  # vermont25 hardly warms with more heat in January and overheats in February) never shows its
  # own actor a hot house in training; can one actor learn "too warm, less heat" from every house?
  # Inputs are still each house's own z-scores. Measured (docs/controllers.md): fewer house-hours
  # out of band, but B11 stays hot.
  base: mappo
  options: {share_actor: true}
  description: "MAPPO variant: one actor network shared by every building, each on its own observation."
mappo_shared:
  # For large districts (issue 49): one actor and one critic for every house, each on the house's
  # observation and static sizes (the critic also on the district's mean observation, in place of
  # the district state); an update reads 25 houses drawn at random, so neither the networks nor an
  # update grow with N (benchmarks/scaling.py). Not the SPEC's MAPPO.
  base: mappo
  options: {share_networks: true}
  description: "MAPPO variant: one actor and one critic shared by every house (house sizes as input), 25 houses an update."
mappo_randomised_load:
  # One change to mappo_shared_actor: each training episode scales every house's design load by its
  # own factor in [1/1.6, 1.6], so x = 0.5 is no longer right in every house and only reading the
  # indoor temperature keeps a house in band. Evaluations use the calibrated loads.
  base: mappo
  options: {share_actor: true, load_spread: 1.6}
  description: "MAPPO variant: mappo_shared_actor trained on houses whose design load varies by episode."
mappo_heating_curve:
  # MAPPO learns a near-constant offset to the load curve, which keeps January comfortable but not
  # B11 of vermont25, whose LSTM overheats in February only.
  base: mappo
  options: {hvac_action: heating_curve}
  description: "MAPPO variant: the hvac action is a multiple of each house's load curve instead of a setpoint."

# Tuned MAPPO (issue 47): each option deviates from the SPEC's protocol on purpose (credit,
# exploration, inputs), so the table shows what the architecture can do beside the SPEC's row.
# Chosen by January's protocol return over 3 seeds (benchmarks/study/vermont25_full/NOTES.md).
mappo_tuned:
  # difference: each house's marginal effect on the district's tracking (envs/reward.py);
  # [24, 1]: the setpoint's draw held a day, the battery's hourly (agents/noise.py); the reference
  # scaled per training day so the policy reads r_k (February's is 30 % below January's).
  base: mappo
  options: {comfort_credit: own, tracking_credit: difference, noise_hold_h: [24, 1], init_scale: 0.5,
            entropy_coeff: 0.01, reference_spread: 1.5}
  description: "MAPPO at its best found: marginal-effect tracking credit, own comfort, day-held setpoint noise, a varied reference."
  in_leaderboard: true
mappo_tuned_loop:
  # One change to mappo_tuned: the setpoint loop's state in every observation (envs/observations.py).
  base: mappo
  options: {comfort_credit: own, tracking_credit: difference, noise_hold_h: [24, 1], init_scale: 0.5,
            entropy_coeff: 0.01, reference_spread: 1.5, observe_loop: true}
  description: "MAPPO variant: mappo_tuned with each house's setpoint-loop state observed (a tuning candidate)."

# Tuned I-SAC (issue 47): mappo_tuned's credit, exploration and reference, on I-SAC with one network
# pair shared by every house (a full-budget seed trains in minutes instead of about 2 h: the
# per-house update dominates, benchmarks/scaling.py), SAC's temperature tuned per action dimension
# to a target entropy (agents/isac.py) so a setpoint can commit, and the scored policy of the best
# January protocol return kept (its last one drifts to discomfort: vermont25_full/NOTES.md).
isac_tuned:
  base: isac
  options: {share_networks: true, comfort_credit: own, tracking_credit: difference, noise_hold_h: [24, 1],
            reference_spread: 1.5, auto_alpha: true, alpha_per_dim: true, target_entropy: [-1.0, -1.0],
            keep_best: true}
  description: "I-SAC at its best found: shared networks, marginal-effect credit, own comfort, day-held setpoint noise, tuned temperatures."
  in_leaderboard: true

# The hybrid (agents/hybrid.py): the same changes to its I-SAC agents; the battery MPC still tracks.
hybrid_auto_alpha:
  base: hybrid
  options: {building_options: {auto_alpha: true}}
  description: "Hybrid variant: its I-SAC's entropy temperature auto-tuned (target entropy -|A| per agent)."
hybrid_own_comfort:
  base: hybrid
  options: {building_options: {comfort_credit: own}}
  description: "Hybrid variant: its I-SAC agents get a per-agent reward (shared tracking plus own comfort)."
hybrid_local_reward:
  base: hybrid
  options: {building_options: {comfort_credit: own, tracking_credit: own}}
  description: "Hybrid variant: its I-SAC agents get a local reward, own comfort plus their house tracking its share of r_k."
hybrid_day_noise:
  base: hybrid
  options: {building_options: {noise_hold_h: 24}}
  description: "Hybrid variant: its I-SAC agents' exploration noise held for a day instead of redrawn every hour."
hybrid_heating_curve:
  base: hybrid
  options: {building_options: {hvac_action: heating_curve}}
  description: "Hybrid variant: its I-SAC's hvac action is a multiple of each house's load curve instead of a setpoint."

# Tuned hybrid (issue 47): isac_tuned's options on its building agents (the hvac only: the battery
# MPC holds the batteries), the MPC forecasting each training day's scaled r_k (reference_spread).
# Its agents' tracking credit at 4x the protocol's weight (w_track 1/3): on one screened seed the
# kept policy's January protocol return read -83.3 at 1x, -76.1 at 2x, -73.5 at 4x, -80.0 at 8x
# (benchmarks/study/vermont25_probes/NOTES.md); the protocol's return, at 1/12, still chooses.
# Scored every 5 episodes: its best policies come within the first 5 to 20. Its comfort counted
# from 0.5 K under the band's top ([0, 0.5]): a preheat then stops short of overshooting 24 degC,
# the best January return among the screens within the comfort limits on January.
hybrid_tuned:
  base: hybrid
  options: {building_options: {share_networks: true, comfort_credit: own, tracking_credit: difference,
                               noise_hold_h: [24], reference_spread: 1.5, auto_alpha: true, alpha_per_dim: true,
                               target_entropy: [-1.0], keep_best: true, w_track: 0.3333333333333333,
                               eval_every: 5, comfort_margin_k: [0.0, 0.5]}}
  description: "Hybrid at its best found: the battery MPC beside isac_tuned's building agents (shared networks, marginal-effect credit at 4x weight, a 0.5 K margin under the band's top)."
  in_leaderboard: true

# Fixed controllers
midpoint_heating_curve:
  # What the heating_curve meaning gives a learner (the *_heating_curve variants) for free.
  base: midpoint
  options: {hvac_action: heating_curve}
  description: "Every heat pump at the heating curve's midpoint (each house's calibrated load line), batteries idle."

mpc_equity:
  # The study's suggestion that equity could be a constraint (issue 50): a min-max comfort term,
  # the worst house's planned slack over the horizon at 3000 per K.h (ten houses' w_comfort).
  base: mpc
  options: {equity_weight: 3000.0}
  description: "MPC variant: a min-max comfort term on the worst house's planned discomfort (equity)."
