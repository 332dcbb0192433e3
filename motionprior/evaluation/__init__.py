"""The paper's evaluation (sec. 5): leave-one-out / k-fold reconstruction of held-out clips."""
