"""Evaluation of registrars on bags (``regtr-eval``, ``regtr-compare``): inputs and ground truth, runners
(REGTR pipeline and baselines), scoring, reports and plots."""
