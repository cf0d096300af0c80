# Speed-robustness experiment (paper, Fig. "increasing the maximum moving speed"): trained
# with paths driven at 0.2 m/s; evaluate at 0.4/0.6/0.8 with the planner's speed option.
base: default
env:
  speed: 0.2
