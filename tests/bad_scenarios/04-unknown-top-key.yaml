# expect: did you mean 'robots'
robot: {count: 5}
