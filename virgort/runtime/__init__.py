"""The asyncio runtime: clocks, typed channels, the four tasks and their supervisor."""
