"""Receives 1 s of rlgd's stripped rates (2000 samples at 2 kHz) and prints them."""
import numpy as np
from rlg_client import RateClient

with RateClient() as client:  # rlgd run must be running (same user, same prefix)
    rows = client.recv_batch(2000, timeout=5.0)  # numpy array of rlg_client.DTYPE
    rms = np.degrees(rows["rate_rad_s"]).std(axis=0)
    print(f"{len(rows)} samples, gaps {client.tracker.gaps}, rate RMS {rms} deg/s")
    print(f"angle turned {np.degrees(rows['dtheta_rad'].sum(axis=0))} deg")
