"""Timed plans: schedules, the plan file, its binding to a scenario, validation and robustness."""
