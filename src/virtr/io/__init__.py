"""File formats. Every writer is atomic: readers see the old file or the new one, never half."""
