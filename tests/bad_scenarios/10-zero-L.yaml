# expect: L ≠ 0
robots: {count: 3, L: 0}
