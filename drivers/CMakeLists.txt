# SocketCAN / CANopen CiA 402 drivers and the simulated rig arrive with issues 3 and 4.
