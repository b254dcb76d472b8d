"""Flying real robots: PX4 over DDS (``px4_msgs`` on Cyclone DDS) and ArduSub over MAVLink (pymavlink), NED/FRD
conversions (:mod:`spaceval.models.frames`), the safety supervisor, and spaceval's plants served as a PX4-like or
ArduSub-like vehicle (``spaceval sil``)."""
