"""Ground-truth worlds of the digital twin: procedural presets, markers, repeat-day changes."""
