"""Runnable tools that evaluate the paper's passivity controllers.

Run them from the repository root as ``python -m baselines.<tool>``.
"""
