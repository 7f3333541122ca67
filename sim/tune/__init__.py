"""Controller tuning (``pin-dem tune``): Optuna over the gains, each candidate on the same
campaign draws, a robust cost, the study in an RDB storage, a held-out comparison."""
