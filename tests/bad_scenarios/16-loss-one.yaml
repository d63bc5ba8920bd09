# expect: comms.loss
comms: {loss: 1.0}
