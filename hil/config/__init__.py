"""Configuration: TOML into typed dataclasses; schema, overrides, vocabulary, one module per section
family."""
