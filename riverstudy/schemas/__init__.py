"""Package data: the study config schema (config.schema.yaml), loaded by riverstudy.config."""
