"""The validation harness: renders scenarios, feeds the sensors what a crane would, scores, reports."""
