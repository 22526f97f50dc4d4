"""The paper's §4 and nowhere else: the steerable-nips automaton, its compiled tables,
and the one rule that says whether a maneuver is within spec."""
