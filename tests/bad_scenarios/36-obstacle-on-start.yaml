# expect: world
world:
  obstacles: [{center: [0, 0], size: [3, 3]}]
