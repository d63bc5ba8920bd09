# expect: law.kf
law: {name: coupled, kf: "strong"}
