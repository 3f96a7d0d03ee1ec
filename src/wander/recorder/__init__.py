"""Recording of the bus to MCAP. Arrives with its issue."""
