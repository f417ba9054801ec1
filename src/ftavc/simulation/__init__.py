"""ftavc.simulation."""
