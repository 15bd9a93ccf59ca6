"""The rover of seed 004: simulated arena rover, serial line-protocol driver, and its pty fake."""
