"""Campaigns: every controller on every scenario through the graph, and the demo."""
