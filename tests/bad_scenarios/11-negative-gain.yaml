# expect: law.kg
law: {name: coupled, kg: -1}
