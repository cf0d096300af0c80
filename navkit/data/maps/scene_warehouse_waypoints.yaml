# A warehouse route given as explicit waypoints (the global path), with two boxes on top of
# the map: a pallet left in the cross aisle and one at the dock.
map: warehouse.yaml
robots:
  - start: [2.5, 19.3, 0.0]
    goal: [24.5, 1.7, 0.0]
route: [[13.6, 19.0], [13.6, 10.0], [24.5, 10.0]]
rects:
  - [9.0, 10.5, 0.8, 0.8, 0.0]
  - [21.0, 5.0, 1.0, 1.0, 0.3]
time_limit: 180.0
name: warehouse-waypoints
