"""Agents as a swarm run starts them: ``sim_agent``, the agent with the simulated radio in front
of its neighbour table, and ``agent_host``, several such agents sharing one process."""
