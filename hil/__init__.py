"""tbg-hil: predefined-time TBG control (Becerra et al.) on a Dynamixel MX-28T, at 1 kHz."""

__version__ = "0.1.0"
