# expect: did you mean 'door'
world:
  walls: [{name: wall, start: [20, -15], end: [20, 15], doors: [{name: door, at: 15, width: 3}]}]
plan:
  - trigger: {kind: near, robots: [1], feature: dor, distance: 6}
