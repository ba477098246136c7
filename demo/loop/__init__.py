"""The closed loop: a replayed session (filter -> commit -> plan -> preview -> answer),
its report, and the robot-motion cost of every guess."""
