# expect: invalid YAML
robots: {count: 5
law: coupled
