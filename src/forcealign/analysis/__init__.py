"""Analysis of probes, apart from the simulation that makes them: fidelity of a cheaper
protocol to the reference one, and what Drake's contact surfaces say about a reading."""
