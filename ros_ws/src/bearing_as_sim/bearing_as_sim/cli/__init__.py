"""Command-line tools: flag parsing, the experiment, the bringup and the figures."""
