a: &a [*a]
name: r
