# expect: states[0].unit: expected a unit such as 'm' or 'rad/s', got the number 1
# schema: invalid
name: unitnumber
states:
  - {name: x, min: -1, max: 1, unit: 1}
dynamics:
  x: -x
