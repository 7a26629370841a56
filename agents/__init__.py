"""Learned dissipators: training, evaluation and export (``python -m agents.<tool>``).

Needs the ``train`` extra (stable-baselines3, torch).
"""
