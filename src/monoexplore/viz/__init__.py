"""Pictures people look at: floor plans, trajectories, camera mosaics. Visualisation reads
results after the fact (or subscribes to them); it never runs inside an algorithm loop."""
