# expect: comms.latency_neighbour
comms: {latency_neighbour: -0.1}
