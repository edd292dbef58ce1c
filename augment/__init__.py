"""Augment: pure perturbations of gesture streams and the N-times pipeline with provenance."""
