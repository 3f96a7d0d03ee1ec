"""FT sensor to wrench stream; the mock driver is a simulated walking person."""
