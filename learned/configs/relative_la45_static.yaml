# relative_la45.yaml's run (200k env steps) continued from its checkpoint (replay buffer,
# optimiser and counters included) with the scene mix moved toward the static families, the two
# furthest below their targets (static16 0.89 / 0.97, static24 0.855 / 0.95), keeping every
# dynamic family in the mix so dyn4x4 does not regress. Same follower and steering-change
# penalty, so delta-theta stays where it is. Its 287k snapshot is the shipped default.
#   navkit train pathrl --config relative_la45_static --init-from runs/pathrl/la45_ft \
#       --steps 400000 --out runs/pathrl/la45_static
base: relative_la45
run:
  max_wall_time: 3000
curriculum:
  stages:
    - {name: static_ft, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.35, 0.35, 0.15, 0.05, 0.10]}
