# expect: robots[2].m
robots:
  - {m: 10}
  - {m: -1}
