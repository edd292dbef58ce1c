"""Trainers: PyTorch models, the shared training loop, evaluation, plots and export."""
