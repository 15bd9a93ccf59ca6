"""The tracked rover (Human-in-the-loop Transfer Learning): simulated arena rover, serial line-protocol driver, and its pty fake."""
