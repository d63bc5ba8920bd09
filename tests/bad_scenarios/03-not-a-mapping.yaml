# expect: a mapping of sections
- just
- a list
