# expect: law.kg
law: {name: coupled, kg: [[1, 0, 0], [0, 1, 0]]}
