# expect: comms.order
comms: {order: random}
