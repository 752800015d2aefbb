"""Experiments (algorithms x seeds x subsets, trained then evaluated) and their reports: above training and evaluation."""
