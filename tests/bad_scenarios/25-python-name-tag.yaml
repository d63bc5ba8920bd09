# expect: invalid YAML
seed: !!python/name:os.system
