"""State estimation: track irregularity and wheel forces from measured accelerations."""
