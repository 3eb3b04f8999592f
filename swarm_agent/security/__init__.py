"""Who may speak for a vehicle: peer-state keys and signatures (docs/security.md)."""
