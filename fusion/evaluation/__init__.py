"""Leave-one-participant-out evaluation of BF, BF+TP and BF+TP+OA."""
