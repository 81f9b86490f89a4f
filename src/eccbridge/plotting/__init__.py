"""Dependency-free pictures for the docs (SVG line plots)."""

from eccbridge.plotting.svg import Series, line_plot, nice_ticks, write_svg

__all__ = ["Series", "line_plot", "nice_ticks", "write_svg"]
