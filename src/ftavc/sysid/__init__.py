"""ftavc.sysid."""
