"""Planning: problem model, visit order, exact bound, GKA, region SOCPs, trajectories (Fig. 4)."""
