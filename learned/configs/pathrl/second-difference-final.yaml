# pathrl/second-difference-final: second-difference.yaml trained on to 213,558 env steps.
#   navkit train pathrl --config second-difference-final
base: second-difference
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 213558
