# Warehouse layout modelled on the THÖR-MAGNI lab (Örebro University), metres.
# Recorded area ~19 m x 8 m; the seven visitor goals are those of one recording day
# (published in millimetres, converted here). Obstacles are shelves, tables and racks in
# the middle of the room; carriers move boxes / buckets / storage bins / a large object
# between the source and target stations; visitors draw a card at the card spot next to
# each goal. The robot starts in the middle of the room (Scenario 2: it stays there) and
# parks on the east side, where the HRI spot and the storage-bin target are.
name: thor_magni
units: m
walls: [-9.5, -4.0, 9.5, 4.0]

obstacles:
  - {name: shelf_1, kind: shelf, polygon: [[-5.6, 0.5], [-3.8, 0.5], [-3.8, 1.3], [-5.6, 1.3]]}
  - {name: rack_1, kind: rack, polygon: [[-0.6, 0.9], [1.2, 0.9], [1.2, 1.5], [-0.6, 1.5]]}
  - {name: table_1, kind: table, polygon: [[-2.8, -2.0], [-1.4, -2.0], [-1.4, -0.9], [-2.8, -0.9]]}
  - {name: shelf_2, kind: shelf, polygon: [[2.4, -1.4], [4.2, -1.4], [4.2, -0.6], [2.4, -0.6]]}
  - {name: table_2, kind: table, polygon: [[5.0, 0.9], [6.6, 0.9], [6.9, 1.5], [6.2, 2.1], [5.1, 1.9]]}
  - {name: rack_2, kind: rack, polygon: [[-6.8, -2.0], [-5.8, -2.0], [-5.8, -0.8], [-6.8, -0.8]]}

stations:
  # visitor goals (DESIGN.md §3, mm -> m)
  - {name: goal_1, kind: goal, position: [8.868, 2.755]}
  - {name: goal_2, kind: goal, position: [9.268, -0.095]}
  - {name: goal_3, kind: goal, position: [-1.006, -3.815]}
  - {name: goal_4, kind: goal, position: [-7.476, -3.024]}
  - {name: goal_5, kind: goal, position: [-8.652, -0.716]}
  - {name: goal_6, kind: goal, position: [-6.972, 2.657]}
  - {name: goal_7, kind: goal, position: [-0.408, 3.117]}
  # card-draw spots, 0.7 m from each goal towards the room centre
  - {name: card_1, kind: card, position: [8.20, 2.55]}
  - {name: card_2, kind: card, position: [8.57, -0.09]}
  - {name: card_3, kind: card, position: [-0.83, -3.14]}
  - {name: card_4, kind: card, position: [-6.83, -2.76]}
  - {name: card_5, kind: card, position: [-7.95, -0.66]}
  - {name: card_6, kind: card, position: [-6.32, 2.41]}
  - {name: card_7, kind: card, position: [-0.32, 2.42]}
  # carrier tasks: pick at a source, deliver at a target (boxes west -> east,
  # buckets east -> west, the large object corner to corner)
  - {name: box_source_1, kind: box_source, position: [-4.7, 1.9]}
  - {name: box_source_2, kind: box_source, position: [-4.3, -1.5]}
  - {name: box_target_1, kind: box_target, position: [6.0, 0.3]}
  - {name: box_target_2, kind: box_target, position: [3.3, -2.0]}
  - {name: bucket_source_1, kind: bucket_source, position: [4.2, 2.6]}
  - {name: bucket_source_2, kind: bucket_source, position: [7.8, 1.0]}
  - {name: bucket_target_1, kind: bucket_target, position: [-6.3, -2.6]}
  - {name: bucket_target_2, kind: bucket_target, position: [-4.7, -0.1]}
  - {name: lo_source_1, kind: lo_source, position: [-8.2, 1.5]}
  - {name: lo_source_2, kind: lo_source, position: [-3.2, 3.2]}
  - {name: lo_target_1, kind: lo_target, position: [7.6, -2.7]}
  - {name: lo_target_2, kind: lo_target, position: [1.5, -3.2]}
  - {name: bin_source_1, kind: bin_source, position: [-3.1, 0.0]}
  - {name: bin_source_2, kind: bin_source, position: [1.9, 2.6]}
  - {name: bin_target_1, kind: bin_target, position: [6.3, -2.4]}
  # human-robot interaction spot next to the parked robot
  - {name: hri_1, kind: hri, position: [4.9, -1.4]}

areas:
  - {name: robot_start, kind: robot_start, bounds: [-0.6, -1.0, 0.6, -0.2]}
  - {name: robot_park, kind: robot_park, bounds: [5.6, -1.8, 7.0, -1.0]}
