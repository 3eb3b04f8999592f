"""Safety and liveness campaigns: thousands of random encounters flown in vectorised batches."""
