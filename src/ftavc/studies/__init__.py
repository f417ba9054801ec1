"""ftavc.studies."""
