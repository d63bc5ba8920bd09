# expect: formation.half_angle_deg
formation: {shape: wedge, half_angle_deg: 95}
