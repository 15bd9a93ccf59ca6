"""The arm's REST server: the state machine (``state``), its HTTP app (``app``), the request models
and guards (``models``) and the simulated backend (``fake``); the Dynamixel server is another backend."""
