# expect: did you mean 'forward'
motion: {kind: path, path: [{kind: forwards, distance: 5}]}
