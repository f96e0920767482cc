"""Machine presets shipped with clearmon (TOML)."""
