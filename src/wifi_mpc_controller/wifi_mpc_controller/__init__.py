"""Package wifi_mpc_controller (see package.xml for what it holds)."""
