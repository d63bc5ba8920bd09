# expect: invalid YAML
law:
	name: coupled
