"""``craneval evaluate``: the modules under test on any scenario, scored against the truth."""
