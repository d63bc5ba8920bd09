# expect: seed
seed: -4
