# expect: integration.duration
integration: {duration: .inf}
