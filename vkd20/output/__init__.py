"""Outputs: the rendered frame (result, sidecar), image and animation writers, what the CLI prints."""
