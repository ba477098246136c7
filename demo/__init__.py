"""The closed-loop demo and the ``mrfetch`` command line."""
