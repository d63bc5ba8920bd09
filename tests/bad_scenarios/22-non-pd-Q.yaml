# expect: law.Q
law: {name: passivity, Q: [[1, 2], [2, 1]]}
