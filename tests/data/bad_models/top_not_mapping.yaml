# expect: a model file is a mapping
# schema: invalid
- name: list
- states: []
