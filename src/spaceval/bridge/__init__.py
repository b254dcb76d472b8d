"""Flying real robots: the PX4 bridge over DDS (``px4_msgs`` on Cyclone DDS), NED/FRD conversions
(:mod:`spaceval.models.frames`), the safety supervisor, and spaceval's plants served as a PX4-like vehicle."""
