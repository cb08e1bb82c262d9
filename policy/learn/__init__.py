"""Training loops of the learning stack, one module per stage (teachers first)."""
