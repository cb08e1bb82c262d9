"""The TARS student's side of the world: what it sees (`inputs`), where touch will happen
(`affordance`, VTA, with its `labels`), and the student policy itself (`student`)."""
