"""The batch experiment of paper section VI: ``run`` (CLI), metrics, figures."""
