# expect: law.dg
law: {name: coupled, dg: .nan}
