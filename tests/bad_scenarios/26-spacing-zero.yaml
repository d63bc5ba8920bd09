# expect: formation.spacing
formation: {shape: line, spacing: 0}
