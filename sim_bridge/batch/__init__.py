"""The batch simulator: many aircraft and many swarms stepped together in arrays, in one process,
on the agent's own controller (``engine``, the NumPy engine, and ``kernel``, the same laws
compiled), with the air they fly in (``air``), agents falling silent (``silence``) and one
scenario flown and recorded (``simulate``, ``swarm-sim batch``)."""
