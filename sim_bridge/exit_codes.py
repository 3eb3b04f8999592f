"""Exit status of swarm-sim, one meaning each (scripts and CI branch on them)."""

EXIT_OK = 0  # run completed, no separation violation
EXIT_CONFIG = 2  # configuration refused (argparse also exits 2 on bad arguments)
EXIT_SEPARATION_VIOLATION = 3  # some pair came closer than r, or auxiliaries closer than r_alpha
EXIT_PROCESS_FAILED = 4  # a SITL or agent process died (multi-process runs)
EXIT_NOT_READY = 5  # the swarm was not ready in time (multi-process runs)
EXIT_INTERRUPTED = 130  # stopped by Ctrl-C / SIGINT (the shell convention, 128 + 2)
