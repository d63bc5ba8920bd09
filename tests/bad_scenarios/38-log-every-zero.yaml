# expect: integration.log_every
integration: {log_every: 0}
