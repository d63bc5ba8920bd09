# expect: robots
robots: {count: 1}
