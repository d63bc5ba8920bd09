# expect: did you mean 'wedge'
formation: {shape: wegde}
