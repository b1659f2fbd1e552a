"""The plain domain types every layer may use: tasks, stations, the drone, weights, rules,
settings."""
