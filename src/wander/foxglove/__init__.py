"""The Foxglove live bridge: the bus to a Foxglove WebSocket server."""
