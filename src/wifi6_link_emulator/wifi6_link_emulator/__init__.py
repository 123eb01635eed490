"""Package wifi6_link_emulator (see package.xml for what it holds)."""
