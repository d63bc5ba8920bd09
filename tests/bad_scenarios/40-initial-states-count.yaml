# expect: initial.states
robots: {count: 3}
initial: {states: [[0, 0, 0, 0, 0]]}
