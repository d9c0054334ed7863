name: nanb
states: [{name: x, min: .nan, max: .inf}]
dynamics: {x: -x}
