"""The regression gate: statistics, comparison, the baseline format, outputs and the gate suite."""
