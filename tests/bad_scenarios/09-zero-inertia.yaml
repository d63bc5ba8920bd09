# expect: robots.J
robots: {count: 3, J: 0}
