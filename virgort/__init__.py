"""virgort — an asyncio real-time runtime for VIRGO miniature spherical robots.

Magnetic obstacle detection (one magnetometer between two opposing magnets) and the
interruptive stop-turn-go avoidance protocol on top of a pure-pursuit waypoint
controller, after Wu et al., Sensors 2017.
"""

__version__ = "0.1.0"
