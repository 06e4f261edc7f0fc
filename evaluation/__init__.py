"""Evaluation of tracking output against MOTChallenge ground truth."""
