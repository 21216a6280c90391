"""The HTTP and WebSocket API of `vantage serve` (SPEC 2.5)."""
