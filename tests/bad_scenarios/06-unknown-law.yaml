# expect: did you mean 'coupled'
law: {name: coupld}
