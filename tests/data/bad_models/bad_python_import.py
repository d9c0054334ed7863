"""expect: importing"""
raise RuntimeError("this model file fails on import")
