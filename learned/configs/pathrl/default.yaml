# pathrl/default, the shipped PathRL policy: steering-relative-tuned.yaml's runs, then its
# checkpoint (replay buffer, optimiser, counters) continued for 87,312 env steps (to 287,312 in
# the model's counter) with the scene mix moved toward static16 and static24, the two families
# furthest below their targets, every dynamic family kept in the mix. Same follower and
# steering-change penalty.
#   navkit train pathrl --config default
base: steering-relative-tuned
chain:
  - config: steering-relative-tuned
carry: checkpoint
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 87312
  max_wall_time: 3000
  curriculum:
    - {name: static_ft, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.35, 0.35, 0.15, 0.05, 0.10]}
