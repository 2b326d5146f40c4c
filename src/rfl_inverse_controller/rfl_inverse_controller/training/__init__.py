"""Training pipeline for neural inverse-model controllers (torch; not needed at run time)."""
