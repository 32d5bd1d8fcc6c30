"""Offline command-line tools (no running graph needed)."""
