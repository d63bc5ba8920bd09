# expect: robots
robots: {count: 3}
formation: {shape: diamond}
