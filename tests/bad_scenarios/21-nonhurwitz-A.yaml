# expect: law.A
law: {name: passivity, A: [[1, 0], [0, -1]]}
