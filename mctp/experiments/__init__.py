"""Experiments: configs that compare solvers, a resumable runner, and reports."""
