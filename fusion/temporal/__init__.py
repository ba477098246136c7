"""Temporal priors: GMMs over speech-vs-modality time lags (dT = T_speech - T_modality)
with missing entries, and their MAP adaptation to one participant (Reynolds et al. 2000)."""
