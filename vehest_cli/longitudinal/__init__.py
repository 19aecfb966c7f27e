"""Total-mass estimation from longitudinal dynamics (Randon et al.; ALGORITHMS.md section 5):
derived signals, validity selection, force models and their calibration artifacts."""
