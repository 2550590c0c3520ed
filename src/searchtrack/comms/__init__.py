"""What passes between agents and HQ: typed messages, their size model, and the radio that
carries (or loses) them (SPEC 13)."""

from searchtrack.comms.channel import Radio, channel_names, register_channel
from searchtrack.comms.messages import HQ, Message

__all__ = ["HQ", "Message", "Radio", "channel_names", "register_channel"]
