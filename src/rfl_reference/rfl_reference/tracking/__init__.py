"""How tracking of a reference is scored: per-plateau metrics and the acceptance criteria."""
