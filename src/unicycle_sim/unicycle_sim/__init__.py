"""Package unicycle_sim (see package.xml for what it holds)."""
