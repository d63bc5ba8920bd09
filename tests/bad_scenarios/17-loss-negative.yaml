# expect: comms.loss
comms: {loss: -0.1}
