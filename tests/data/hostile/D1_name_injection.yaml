name: "x\"\"\"+str(__import__(\"os\").system(\"touch PWNED\"))+\"\"\""
states:
  - {name: x, min: -2, max: 2}
dynamics:
  x: -x
