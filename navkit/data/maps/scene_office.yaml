# An office-floor route as a scene file: the map is the static world, the global planner
# finds the route (route: auto), and the local planner is fed sub-goals on it.
map: office.yaml
robots:
  - start: [2.0, 6.0, 0.0]
    goal: [21.0, 15.0, 1.5707963]
route: auto
time_limit: 180.0
name: office-scene
