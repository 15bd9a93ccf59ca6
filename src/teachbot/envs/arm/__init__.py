"""The OpenMANIPULATOR-X's envs (Deep RL for Robotic Manipulation): arm-reach and arm-reach-real (``reach``), the batched
ArmReachVec (``vec``), arm-reach-rest on a REST arm (``rest``) and arm-reach-image, whose state is
a camera frame's embedding (``image``; it sits above the perception layer)."""
