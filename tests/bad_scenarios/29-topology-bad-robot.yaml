# expect: topology[2]
robots: {count: 3}
topology: [[2, 3], [7], [1, 2]]
