"""HTTP routes, one module per resource; every module exporting ``router`` is included."""
