# pathrl/box-map: second-difference.yaml with the box action map h = a * h_max (every path within
# 5 1/m, at most about 39 degrees of turn per path). Two runs: the curriculum's static stages by
# the success rules alone (96,544 env steps), then, continued from that checkpoint with the same
# stages, static16 also ending after 60,000 env steps in it (the box map's rolling success
# plateaued at 0.80-0.85 there, under the 0.95 rule), to 206,338 env steps in all.
#   navkit train pathrl --config box-map
base: second-difference
env:
  action_map: box
chain:
  - name: success-rules
    run:
      total_env_steps: 96544
      curriculum:
        - {name: static4, families: [static4], promote_success: 0.85, window: 100, min_episodes: 100}
        - {name: static16, families: [static16], promote_success: 0.95, window: 200, min_episodes: 300}
        - {name: dynamic, families: [dyn4x4, ped6, agents8, static16], weights: [0.35, 0.25, 0.15, 0.25]}
carry: checkpoint
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 109794
