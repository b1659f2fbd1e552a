"""The scenario: its TOML file, presets, builder, station siting, plausibility and fingerprint."""
