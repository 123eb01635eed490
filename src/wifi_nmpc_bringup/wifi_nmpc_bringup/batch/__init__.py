"""The batch loop: episodes (``loop``), the worker pool (``workers``)."""
