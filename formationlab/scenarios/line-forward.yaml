name: line-forward
description: Five robots in a line, coupled law, move forward 24 m (the paper's line-formation run)
robots: {count: 5, m: 10.0, J: 1.0, L: 0.5, radius: 0.3}
law: {name: coupled}
formation: {shape: line, spacing: 2.0}
motion:
  kind: path
  cruise_speed: 0.5
  max_accel: 0.25
  path:
    - {kind: forward, distance: 24.0}
initial: {offset: [-1.0, 0.0], position_noise: 0.3, heading_noise: 0.2}
integration: {duration: 60.0}
seed: 1
