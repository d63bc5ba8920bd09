# expect: doors[1].width
formation: {shape: wedge}
world:
  walls: [{name: wall, start: [20, -15], end: [20, 15], doors: [{name: door, at: 15, width: 1.0}]}]
plan:
  - trigger: {kind: near, robots: [1], feature: door, distance: 6}
    formation: {half_angle_deg: 30}
