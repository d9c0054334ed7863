name: !!python/object/apply:os.system ["touch PWNED"]
states: [{name: x, min: -1, max: 1}]
dynamics: {x: -x}
