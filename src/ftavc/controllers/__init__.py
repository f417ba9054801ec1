"""ftavc.controllers."""
