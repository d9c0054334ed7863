# expect: a model file is a mapping
- name: list
- states: []
