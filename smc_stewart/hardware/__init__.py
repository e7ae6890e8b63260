"""Bridge back-ends: simulated limb plants and CANopen CiA 402 drives."""
