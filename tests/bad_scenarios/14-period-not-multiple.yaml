# expect: control_period
integration: {dt: 0.001, control_period: 0.0105}
