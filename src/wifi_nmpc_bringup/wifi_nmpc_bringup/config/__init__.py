"""Scenario files and their validated configuration (``scenario``, ``graph``)."""
