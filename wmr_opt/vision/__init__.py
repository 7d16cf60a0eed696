"""Camera calibration (Tsai's coplanar method) and robot localisation from an overhead camera."""
