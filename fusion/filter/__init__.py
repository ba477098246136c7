"""The discrete Bayes filter of Whitney et al. (2016): pure predict/update steps, the
spatial and keyword-speech likelihoods, per-person calibration, the fitted BF model,
the batched replay, the live BeliefFilter and a per-row filterpy reference."""
