# expect: plan[1].trigger.robots
robots: {count: 5}
world:
  obstacles: [{name: box, center: [20, 0], size: [8, 8]}]
plan:
  - trigger: {kind: near, robots: [9], feature: box, distance: 8}
    formation: {shape: column}
