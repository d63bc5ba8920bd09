# expect: law.kgg
law: {name: coupled, kgg: 2}
