"""Recordings: virgort's streams to MCAP in Foxglove's schemas (`writer`), the channel
table (`channels`), and reading them back (`reader`)."""
