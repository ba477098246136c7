"""What stands in for hardware and people, and the program: the simulated
participants, the default data, the closed loop and the ``mrfetch`` command line."""
