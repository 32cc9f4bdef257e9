"""Evaluation: baselines, the paper's scenarios, monitoring metrics, experiments and plots."""
