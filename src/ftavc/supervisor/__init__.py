"""ftavc.supervisor."""
