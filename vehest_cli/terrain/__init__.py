"""Terrain classification from wheel vibration (Ward and Iagnemma; ALGORITHMS.md section 6):
road profile through the inverse quarter car, impulses, spatial-spectrum features, SVM."""
