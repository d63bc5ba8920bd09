# expect: invalid YAML
law: !!python/object/apply:os.system ["echo hacked"]
