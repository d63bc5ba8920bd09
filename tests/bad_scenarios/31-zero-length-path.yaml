# expect: distance
motion: {kind: path, path: [{kind: forward, distance: 0}]}
