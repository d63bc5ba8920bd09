# expect: law.k
law: {name: saturated, k: [[1, 0], [0, 1]]}
