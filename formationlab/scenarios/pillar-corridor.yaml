name: pillar-corridor
description: Five robots in a 2 m wedge plan their own way down a 10 m corridor past a pillar, splitting into two lanes round it (goal + plan auto), coupled law
robots: {count: 5, m: 10.0, J: 1.0, L: 0.5, radius: 0.3}
law: {name: coupled}
formation: {shape: wedge, spacing: 2.0, half_angle_deg: 45.0, centre: centroid}
motion: {kind: goal, start: [0.0, 0.0, 0.0], goal: [50.0, 0.0], cruise_speed: 0.5, max_accel: 0.25}
initial: {position_noise: 0.2, heading_noise: 0.1}
world:
  walls:
    - {name: side_right, start: [-10.0, -5.0], end: [60.0, -5.0]}
    - {name: side_left, start: [-10.0, 5.0], end: [60.0, 5.0]}
    - {name: back, start: [-10.0, -5.0], end: [-10.0, 5.0]}
    - {name: end, start: [60.0, -5.0], end: [60.0, 5.0]}
  obstacles:
    - {name: pillar, center: [25.0, 0.0], size: [1.5, 1.5]}
plan: auto
seed: 1
