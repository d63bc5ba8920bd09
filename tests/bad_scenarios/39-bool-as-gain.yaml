# expect: law.kg
law: {name: coupled, kg: true}
